"""The Foxglove layout shipped as docs/foxglove-layout.json (the app's "Import from file" format).

    python -m kinect_nav.telemetry.layout > docs/foxglove-layout.json

Left: the colour image with the corridor overlay, and the floor scene in 3D.
Right: heading, offset and confidence plotted from the estimate; the motor
commands (speed limit plotted, the DRIVE/STOP messages raw) and the daemon's status.
"""

from __future__ import annotations

import json

from kinect_nav.telemetry.publisher import (
    COLOR_TOPIC,
    COMMAND_TOPIC,
    ESTIMATE_TOPIC,
    FLOOR_FRAME_ID,
    FLOOR_TOPIC,
    OVERLAY_TOPIC,
    STATUS_TOPIC,
)


def _plot(*series: tuple[str, str, str]) -> dict:
    return {"paths": [{"value": v, "label": label, "color": color, "enabled": True, "timestampMethod": "logTime"}
                      for v, label, color in series],
            "showLegend": True, "legendDisplay": "floating", "showXAxisLabels": True, "showYAxisLabels": True,
            "isSynced": True, "xAxisVal": "timestamp"}


def _raw(topic: str) -> dict:
    return {"topicPath": topic, "diffEnabled": False, "diffMethod": "custom", "diffTopicPath": "",
            "showFullMessageForDiff": False, "expansion": "all"}


def _split(first, second, direction: str, percent: float) -> dict:
    return {"first": first, "second": second, "direction": direction, "splitPercentage": percent}


def layout() -> dict:
    """The layout as a dict: panel configurations by id, and the split tree placing them."""
    panels = {
        "Image!corridor": {"imageMode": {"imageTopic": COLOR_TOPIC,
                                         "annotations": {OVERLAY_TOPIC: {"visible": True}}},
                           "topics": {}, "layers": {}, "transforms": {}, "publish": {}, "scene": {},
                           "cameraState": {}},
        "3D!floor": {"followTf": FLOOR_FRAME_ID, "followMode": "follow-pose",
                     "topics": {FLOOR_TOPIC: {"visible": True}}, "layers": {"grid": {"layerId": "foxglove.Grid",
                                                                                      "visible": True}},
                     "scene": {}, "transforms": {}, "publish": {}, "cameraState": {}},
        "Plot!heading": _plot((f"{ESTIMATE_TOPIC}.heading_rad", "heading (rad)", "#f5a623")),
        "Plot!offset": _plot((f"{ESTIMATE_TOPIC}.offset_m", "offset (m)", "#4a90e2")),
        "Plot!confidence": _plot((f"{ESTIMATE_TOPIC}.confidence", "confidence", "#7ed321"),
                                 (f"{COMMAND_TOPIC}.confidence", "DRIVE confidence", "#9013fe")),
        "Plot!speed": _plot((f"{COMMAND_TOPIC}.speed_mm_s", "commanded speed limit (mm/s)", "#d0021b")),
        "RawMessages!commands": _raw(COMMAND_TOPIC),
        "RawMessages!status": _raw(STATUS_TOPIC),
    }
    right = _split(_split(_split("Plot!heading", "Plot!offset", "column", 50),
                          _split("Plot!confidence", "Plot!speed", "column", 50), "column", 50),
                   _split("RawMessages!commands", "RawMessages!status", "row", 50), "column", 65)
    tree = _split(_split("Image!corridor", "3D!floor", "column", 60), right, "row", 55)
    return {"configById": panels, "globalVariables": {}, "userNodes": {}, "playbackConfig": {"speed": 1.0},
            "layout": tree}


def build_layout() -> str:
    """The layout as pretty-printed JSON (what docs/foxglove-layout.json holds)."""
    return json.dumps(layout(), indent=2) + "\n"


def _panel_ids(node) -> list[str]:
    if isinstance(node, str):
        return [node]
    return _panel_ids(node["first"]) + _panel_ids(node["second"])


if __name__ == "__main__":  # pragma: no cover - the generator command
    print(build_layout(), end="")
