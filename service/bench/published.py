"""The paper's published numbers (Tables 1-2, section 5.2), as reference values only.

They come from another machine (Intel Core i5 3.0 GHz, 16 GB, no GPU), another draw of 500
random instances per size, OR-Tools and the GA stopped at 1000 iterations without improvement
or 180 s; they are shown next to our rows, never mixed into our gaps. ``None``: not reported.
"""

from __future__ import annotations

#: Citation printed under every table that shows these values.
SOURCE = (
    "paper Tables 1-2 (published: 500 other random instances per size, Intel i5 3.0 GHz; "
    "OR-Tools and GA stopped after 1000 iterations without improvement or 180 s)"
)

#: (n, m) -> approach -> (mean max tour length, mean CPU seconds per instance)
PUBLISHED: dict[tuple[int, int], dict[str, tuple[float, float] | None]] = {
    (50, 5): {
        "OR-Tools": (2.121, 0.905),
        "GA": (2.590, 3.624),
        "DisPN": (2.143, 0.024),
        "DAN": (2.314, 0.192),
        "gnPN": (2.174, 0.001),
    },
    (50, 10): {
        "OR-Tools": (2.026, 0.966),
        "GA": (2.482, 3.991),
        "DisPN": (1.995, 0.027),
        "DAN": (2.037, 0.240),
        "gnPN": (1.955, 0.001),
    },
    (100, 5): {
        "OR-Tools": (2.414, 9.908),
        "GA": (3.246, 8.803),
        "DisPN": (2.493, 0.048),
        "DAN": (2.729, 0.449),
        "gnPN": (2.484, 0.003),
    },
    (100, 10): {
        "OR-Tools": (2.195, 10.061),
        "GA": (2.921, 12.257),
        "DisPN": (2.135, 0.044),
        "DAN": (2.181, 0.486),
        "gnPN": (2.068, 0.004),
    },
    (200, 5): {
        "OR-Tools": (2.919, 139.011),
        "GA": (4.444, 22.431),
        "DisPN": (3.210, 0.201),
        "DAN": (3.414, 1.819),
        "gnPN": (3.083, 0.045),
    },
    (200, 8): {
        "OR-Tools": (2.647, 132.914),
        "GA": (3.855, 29.459),
        "DisPN": None,
        "DAN": (2.628, 1.772),
        "gnPN": (2.387, 0.028),
    },
    (200, 10): {
        "OR-Tools": (2.772, 129.144),
        "GA": (3.742, 32.542),
        "DisPN": (2.436, 0.161),
        "DAN": (2.420, 1.786),
        "gnPN": (2.261, 0.026),
    },
    (500, 5): {
        "OR-Tools": (9.850, 180.0),
        "GA": (7.344, 83.183),
        "DisPN": (4.891, 0.933),
        "DAN": (5.342, 15.502),
        "gnPN": (4.244, 0.265),
    },
    (500, 8): {
        "OR-Tools": (9.918, 180.0),
        "GA": (6.296, 99.761),
        "DisPN": None,
        "DAN": (3.806, 15.576),
        "gnPN": (3.251, 0.179),
    },
    (500, 10): {
        "OR-Tools": (9.923, 180.0),
        "GA": (5.879, 103.249),
        "DisPN": (3.340, 0.537),
        "DAN": (3.309, 15.757),
        "gnPN": (2.941, 0.153),
    },
    (800, 5): {
        "OR-Tools": (14.787, 180.0),
        "GA": (10.010, 165.935),
        "DisPN": (6.377, 2.575),
        "DAN": (7.327, 61.359),
        "gnPN": (5.195, 0.697),
    },
    (800, 8): {
        "OR-Tools": (14.869, 180.0),
        "GA": (8.617, 174.628),
        "DisPN": None,
        "DAN": (5.034, 61.096),
        "gnPN": (3.895, 0.469),
    },
    (800, 10): {
        "OR-Tools": (14.793, 180.0),
        "GA": (8.181, 180.0),
        "DisPN": (4.304, 1.406),
        "DAN": (4.196, 61.641),
        "gnPN": (3.474, 0.390),
    },
    (1000, 5): {
        "OR-Tools": (18.364, 180.0),
        "GA": (12.524, 180.0),
        "DisPN": (7.432, 4.428),
        "DAN": (8.751, 119.120),
        "gnPN": (5.810, 1.128),
    },
    (1000, 8): {
        "OR-Tools": (18.368, 180.0),
        "GA": (10.847, 180.0),
        "DisPN": None,
        "DAN": (5.841, 119.117),
        "gnPN": (4.282, 0.729),
    },
    (1000, 10): {
        "OR-Tools": (14.853, 180.0),
        "GA": (10.397, 180.0),
        "DisPN": (4.986, 2.366),
        "DAN": (4.868, 119.209),
        "gnPN": (3.831, 0.639),
    },
}

#: Published approaches in the order of the paper's tables.
APPROACHES = ("OR-Tools", "GA", "DisPN", "DAN", "gnPN")


def published_for(num_tasks: int, num_robots: int) -> dict[str, tuple[float, float]]:
    """The published (max tour, seconds) per approach for a size, without missing entries."""
    row = PUBLISHED.get((num_tasks, num_robots), {})
    return {name: value for name, value in row.items() if value is not None}
