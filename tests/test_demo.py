"""The README's main job (until the trainer exists): the platform demo CLI."""

import json

from jaxmca import demo


def test_demo_writes_plot_and_summary_and_keeps_limits(tmp_path):
    assert demo.main(["--out", str(tmp_path)]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert (tmp_path / "platform_demo.png").stat().st_size > 10_000
    assert all(ratio <= 1.0 + 1e-9 for ratio in summary["max_limit_ratio"].values())
    assert summary["steps_limited"] > 0  # the saturated phase really reaches the limits
    assert summary["steps_input_rejected"] == int(2.0 / 0.012)
