"""A sweep figure whose factor takes long values (an inline table of camera positions, as
``scenarios/sweeps/four_cameras.toml`` has): the tick labels are cut with an ellipsis, so the
figure keeps the width of one with short values (a full camera list as one tick label had
pushed every panel apart: 1311 px wide against 1200)."""

from __future__ import annotations

import cv2
import pandas as pd

from bench.judge.report._sweep import TICK_LABEL_CHARS, _factor_figure, _key, _label, tick_label

LONG = {"count": 4, "layout": "list", "positions": [[4.5, 0.0, 2.2], [3.182, 3.182, 2.2], [0.0, 4.5, 2.2],
                                                    [-3.182, 3.182, 2.2]],
        "targets": [[0.0, 0.0, 1.2]] * 4}
SHORT = [{"count": 3}, {"count": 4}, {"count": 6}]
METRICS = [("mpjpe_mm", "MPJPE (mm)"), ("lost_frames", "lost frames"), ("label_accuracy", "label accuracy"),
           ("size_error_pct_max", "max length error (%)")]


def _df(values):
    rows = [{"status": "ok", "cameras": v, "mpjpe_mm": 10.0 + i + s, "lost_frames": 0, "label_accuracy": 0.9,
             "size_error_pct_max": 5.0 + s} for i, v in enumerate(values) for s in range(3)]
    df = pd.DataFrame(rows)
    df["cameras"] = df["cameras"].astype(object)
    return df


def test_a_long_value_is_cut_and_a_short_one_kept():
    long = tick_label(LONG)
    assert len(_label(LONG)) > TICK_LABEL_CHARS
    assert len(long) == TICK_LABEL_CHARS and long.endswith("\u2026") and _label(LONG).startswith(long[:-1])
    assert [tick_label(v) for v in SHORT] == [_label(v) for v in SHORT]


def test_long_values_keep_the_figure_as_wide_as_short_ones(tmp_path):
    widths, captions = [], []
    for name, values in (("short", SHORT + [{"count": 8}]), ("long", SHORT + [LONG])):
        path = tmp_path / f"{name}.png"
        captions.append(_factor_figure(_df(values), "cameras", values, None, [], METRICS, path))
        widths.append(cv2.imread(str(path)).shape[1])
    assert widths[1] <= 1.05 * widths[0], widths
    assert "ellipsis" in captions[1] and "ellipsis" not in captions[0]
    assert _key(LONG) != _key(SHORT[1])        # the long value is its own point, not merged with count=4
