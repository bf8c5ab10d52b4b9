"""
The Foxglove layout of foxglove/rfnn_arm.json, built with foxglove-sdk's layout types.

Topic names and the signal indices come from the interfaces, so the layout follows the
contract (a test regenerates the file and compares). The panels, and why every series is
plotted at its log time: docs/visualization.md, "Foxglove layout".
"""
from __future__ import annotations

from pathlib import Path

from ..interfaces import (BASE_FRAME, COMMANDS, JOINT_STATES, REFERENCE_PATH, ROBOT_DESCRIPTION,
                          SIGNAL_NAMES, SIGNALS)

TIMESTAMP = 'receiveTime'     # the log time: the sim clock in a recording, export, live view

LAYOUT_FILE = Path(__file__).resolve().parents[2] / 'foxglove' / 'rfnn_arm.json'


def _three_d(fl):
    urdf = fl.BaseRendererUrdfLayerSettings(
        instance_id='rfnn-arm-urdf', layer_id='foxglove.Urdf', label='rfnn_arm',
        source_type='topic', topic=ROBOT_DESCRIPTION, display_mode='visual')
    grid = fl.BaseRendererGridLayerSettings(instance_id='rfnn-grid', layer_id='foxglove.Grid',
                                            label='grid (1 m)')
    # the arm moves in base_link's x-z plane (interfaces.plane_point): look at it from -y
    camera = fl.ThreeDeeCameraState(distance=3.0, perspective=True, phi=80.0, theta_offset=0.0,
                                    target_offset=(0.5, 0.0, 0.3))
    return fl.ThreeDeePanel(title='arm', config=fl.ThreeDeeConfig(
        follow_tf=BASE_FRAME, fixed_frame=BASE_FRAME, camera_state=camera,
        layers={'rfnn-arm-urdf': urdf, 'rfnn-grid': grid},
        topics={REFERENCE_PATH: fl.BaseRendererRosMarkerTopicSettings(visible=True)}))


def _plot(fl, title: str, series):
    return fl.PlotPanel(title=title, config=fl.PlotConfig(
        paths=[fl.PlotSeries(value=v, label=label, timestamp_method=TIMESTAMP)
               for v, label in series], show_legend=True))


def layout():
    """
    Return the layout as a foxglove.layouts.Layout.

    Returns
    -------
    foxglove.layouts.Layout
        3D panel on the left; e1/e2 and τ1/τ2 plots on the right.

    """
    import foxglove.layouts as fl
    e = [(f'{SIGNALS}.position[{SIGNAL_NAMES.index(f"y1_{i}")}]', f'e{i} = y1_{i} (rad)')
         for i in (1, 2)]
    tau = [(f'{JOINT_STATES}.effort[{i - 1}]', f'τ{i} applied (N m)') for i in (1, 2)]
    plots = fl.SplitContainer(direction='column', items=[
        fl.SplitItem(content=_plot(fl, 'tracking error', e)),
        fl.SplitItem(content=_plot(fl, 'joint torque', tau)),
    ])
    commanded = fl.PlotSeries(value=f'{COMMANDS}.data[0]', label='τd1 commanded (N m)',
                              timestamp_method=TIMESTAMP, enabled=False)
    plots.items[1].content.config.paths.append(commanded)
    return fl.Layout(content=fl.SplitContainer(direction='row', items=[
        fl.SplitItem(proportion=3, content=_three_d(fl)), fl.SplitItem(proportion=2,
                                                                       content=plots)]))


def layout_json() -> str:
    """Return the layout as the JSON text of foxglove/rfnn_arm.json (newline-terminated)."""
    import json
    return json.dumps(json.loads(layout().to_json()), indent=2, ensure_ascii=False) + '\n'


if __name__ == '__main__':
    LAYOUT_FILE.write_text(layout_json(), encoding='utf-8')
    print(LAYOUT_FILE)
