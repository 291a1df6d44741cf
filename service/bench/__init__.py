"""``gnpn bench``: seeded instance sets, method rows, tables, plots and the HTTP load driver.

Every quality or speed claim of the project is measured here. Heavy optional libraries are
imported in one module each: OR-Tools in ``ortools_mtsp``, matplotlib in ``plots``, httpx in
``http_driver``, torch only through ``service.policy``.
"""
