"""Structured logs: one JSON object per line."""

from __future__ import annotations

import json
import logging
import logging.config

from service.api.logs import JsonFormatter, log_config


def _record(**extra):
    record = logging.LogRecord("gnpn.api.access", logging.INFO, __file__, 1, "request", (), None)
    for key, value in extra.items():
        setattr(record, key, value)
    return record


def test_fields_become_top_level_keys():
    """extra={'fields': ...} entries appear next to ts, level, logger and message."""
    line = JsonFormatter().format(_record(fields={"request_id": "r1", "status": 200}))
    entry = json.loads(line)
    assert entry["request_id"] == "r1" and entry["status"] == 200
    assert entry["level"] == "info" and entry["logger"] == "gnpn.api.access"
    assert entry["message"] == "request" and entry["ts"].endswith("Z")
    assert "\n" not in line


def test_exceptions_stay_on_one_line():
    """A traceback is a JSON string field, so the record is still one line."""
    try:
        raise ValueError("boom")
    except ValueError:
        import sys

        record = _record()
        record.exc_info = sys.exc_info()
    line = JsonFormatter().format(record)
    assert "\n" not in line and "ValueError: boom" in json.loads(line)["exception"]


def test_the_uvicorn_config_is_valid():
    """The dictConfig given to uvicorn (and so to every worker) applies cleanly."""
    logging.config.dictConfig(log_config("WARNING"))
    assert logging.getLogger("gnpn").level == logging.WARNING
    assert isinstance(logging.getLogger("gnpn").handlers[0].formatter, JsonFormatter)
    logging.config.dictConfig(
        {
            "version": 1,
            "disable_existing_loggers": False,
            "loggers": {"gnpn": {"handlers": [], "level": "NOTSET", "propagate": True}},
        }
    )
