"""Schemathesis against the real station's OpenAPI: >= 1000 generated cases, 0 server errors,
0 responses that break the documented schema (status codes, content types, bodies, headers).

The endless MJPEG stream is left out (a response that never ends cannot be validated); every
other operation is fuzzed. Generation is derandomised, so a failure reproduces.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from schemathesis import checks
from schemathesis.core.result import Ok

from tests.e2e.station_server import Station, make_settings, running_station

MIN_CASES = 1000
MAX_EXAMPLES_PER_OPERATION = 100
SKIP = {("GET", "/api/video")}
CHECKS = [
    checks.not_a_server_error,
    checks.status_code_conformance,
    checks.content_type_conformance,
    checks.response_schema_conformance,
    checks.response_headers_conformance,
]


@pytest.fixture(scope="module")
def station(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Station]:
    settings = make_settings(tmp_path_factory.mktemp("schema"))
    with running_station(settings) as st:
        yield st


def _fuzz(
    station: Station, op: Any, label: str, counts: dict[str, int], failures: list[str]
) -> None:
    @settings(
        max_examples=MAX_EXAMPLES_PER_OPERATION,
        deadline=None,
        derandomize=True,
        database=None,
        suppress_health_check=list(HealthCheck),
    )
    @given(case=op.as_strategy())
    def run(case: Any) -> None:
        counts[label] += 1
        response = case.call(base_url=station.base, timeout=10)
        try:
            case.validate_response(response, checks=CHECKS)
        except Exception as exc:
            failures.append(f"{label}: {case.as_curl_command()}: {exc}")
            raise

    try:
        run()
    except Exception as exc:  # recorded; keep fuzzing the other operations
        if not failures or not failures[-1].startswith(label):
            failures.append(f"{label}: {type(exc).__name__}: {exc}")


def test_openapi_fuzzing_finds_no_server_errors_or_schema_violations(station: Station) -> None:
    schema = schemathesis.openapi.from_url(station.base + "/openapi.json")
    counts: dict[str, int] = {}
    failures: list[str] = []
    for result in schema.get_all_operations():
        assert isinstance(result, Ok), f"invalid operation in the schema: {result}"
        op = result.ok()
        if (op.method.upper(), op.path) in SKIP:
            continue
        label = f"{op.method.upper()} {op.path}"
        counts[label] = 0
        _fuzz(station, op, label, counts, failures)
    total = sum(counts.values())
    print(f"schemathesis: {total} cases over {len(counts)} operations: {counts}")
    assert not failures, "\n".join(failures[:5])
    assert total >= MIN_CASES
    assert len(counts) >= 15
