"""``cogmap bench explore`` reports what each service cost: handle times and peak memory from its Health."""

from __future__ import annotations

from benchmarks.explore import SERVICE_METRICS, service_metrics
from benchmarks.suite_report import service_table
from evaluation.harness import service_costs
from schemas.health import Health


def health(service: str, p50: float, p99: float, rss: float) -> Health:
    return Health(service=service, pid=1, uptime_s=1.0, handled=10, published=10, rejected_total=0, dropped=0,
                  handler_errors=0, inbox_depth=0, handle_ms_p50=p50, handle_ms_max=2 * p99, handle_ms_p99=p99,
                  rss_peak_mb=rss)


def test_the_harness_records_p50_p99_max_and_peak_memory() -> None:
    assert service_costs(health("belief", 12.0, 40.0, 210.0)) == {"p50": 12.0, "p99": 40.0, "max": 80.0,
                                                                  "rss_peak_mb": 210.0}


def test_the_service_table_shows_the_medians_over_the_starts() -> None:
    runs = []
    for k in range(3):
        metrics = {"decision_ms_p99": 50.0 + k, "wall_s": 20.0 + k,
                   "service_handle_ms": {"belief": service_costs(health("belief", 10.0 + k, 30.0, 200.0 + k)),
                                         "planner": service_costs(health("planner", 0.1, 9.0 + k, 150.0))}}
        runs.append({**metrics, **service_metrics(metrics)})
    assert set(SERVICE_METRICS) <= set(runs[0])
    text = service_table({"warehouse_large": {"aif": runs}})
    assert "| warehouse_large | aif | 51.0 | 11.0 / 30.0 | 10.0 | 201.0 / 150.0 / - | 21.0 |" in text
