"""Colours, sizes and rates of the viewer, in one place so they can be tuned together."""

from __future__ import annotations

import dataclasses

Rgb = tuple[int, int, int]

EMOTION_RGB: dict[str, Rgb] = {
    "happiness": (230, 180, 30),
    "sadness": (60, 110, 220),
    "fear": (150, 80, 200),
    "anger": (215, 50, 40),
    "neutral": (150, 150, 150),
}
"""One colour per dominant state, shared by the trail, the label and the emotion plot."""

FALLBACK_RGB: Rgb = (120, 120, 120)
"""For a dominant state or behaviour that a future mind may add and this table lacks."""

EVENT_RGB: dict[str, Rgb] = {
    "death": (20, 20, 20),
    "collision": (215, 90, 40),
    "emotion": (150, 80, 200),
    "decision": (120, 120, 120),
}
"""Colours of the event ticks on the plots, one per kind of EVENT_KINDS."""

BEHAVIOUR_RGB: dict[str, Rgb] = {
    "avoid": (215, 90, 40),
    "seek": (40, 160, 90),
    "wall": (70, 110, 200),
}

CHANNEL_RGB: tuple[Rgb, ...] = (
    (215, 50, 40),
    (150, 80, 200),
    (230, 150, 30),
    (200, 60, 140),
    (40, 160, 90),
    (30, 150, 190),
    (230, 190, 30),
    (100, 100, 100),
)
"""Colours of the eight sensation channels (hunger, pain, ... proximity), in rollout order."""


def css(rgb: Rgb, alpha: float = 1.0) -> str:
    """A CSS colour for uPlot, which takes strings."""
    return f"rgba({rgb[0]}, {rgb[1]}, {rgb[2]}, {alpha})"


@dataclasses.dataclass(frozen=True)
class SceneStyle:
    """How the 3D replay draws the recorded state on top of the MJCF geometry."""

    ir_stops: tuple[Rgb, ...] = ((150, 180, 210), (250, 210, 40), (235, 40, 30))
    """IR ray colour from count 0 (nothing in range) through half range to the table's
    maximum (touching), evenly spaced."""
    ir_thickness: float = 0.002
    """Ray thickness (m): thin next to the 55 mm robot, still visible from above."""
    lamp_dark_rgb: Rgb = (75, 65, 55)
    """An emptied lamp: dull brown, so lit lamps (model colour) stand out."""
    halo_scale: float = 1.8
    """Glow sphere around a lit lamp, in lamp radii."""
    halo_opacity: float = 0.25
    odour_rgb: Rgb = (80, 200, 60)
    """The odour disc of a releasing lamp."""
    odour_opacity: float = 0.3
    odour_thickness: float = 0.001
    """Disc height (m); drawn just above the floor so it never hides the robot."""
    floor_cell: float = 0.1
    """Floor grid cell (m): 10 cm squares give the eye a scale."""
    floor_line_rgb: Rgb = (60, 60, 66)
    floor_line_lift: float = 0.0007
    """Grid lines sit this far (m) above the plane, 0.2 mm above the top of mjviser's
    1-mm floor box: close enough to look painted on, far enough not to flicker."""
    trail_seconds: float = 60.0
    """How much of the past the trail shows by default (adjustable in the GUI)."""
    trail_max_points: int = 600
    """Trail points sent per frame at most: the trail is subsampled beyond this."""
    trail_thickness: float = 0.002
    trail_height: float = 0.0015
    """Trail z (m), just above the floor."""
    mood_shell_scale: float = 1.08
    """The translucent shell in the dominant emotion's colour, around the robot's body:
    its size relative to the body's cylinder."""
    mood_opacity: float = 0.85
    """Opacity of that shell: the body shows through, its colour reads at a glance."""
    label_height: float = 0.05
    """Height (m) of the state label above the robot's origin."""
    camera_elevation_deg: float = 65.0
    """Initial camera: looking down on the arena from the south at this elevation."""
    camera_distance: float = 3.1
    """Initial camera distance in arena half-widths."""
    camera_fov_deg: float = 45.0
    follow_distance: float = 0.6
    """How far behind and above the robot the camera rides in *follow* mode (m)."""
    follow_elevation_deg: float = 50.0
    """Elevation of the follow camera above the robot's horizon (degrees)."""
    top_down_distance: float = 3.2
    """Height of the top-down camera, in arena half-widths."""


@dataclasses.dataclass(frozen=True)
class PlotStyle:
    """How the synchronized plots look and how often they refresh."""

    window_seconds: float = 60.0
    """Default span of simulated time the plots show (adjustable in the GUI)."""
    window_past: float = 0.75
    """Fraction of the window before the cursor (to within half a page, as the window
    pages); the rest shows what comes next."""
    max_points: int = 400
    """Points per series sent per refresh at most: plots are subsampled beyond this."""
    page_fraction: float = 0.125
    """The window moves in pages of this fraction of its span, its samples on fixed
    steps, so that between pages the lines stay as they were and only the now-line moves
    (the cursor stays within half a page of `window_past`)."""
    now_steps: int = 120
    """Positions the now-line takes across a window: the plots are sent again only when
    the line moves to the next one (at 1x and 60 s, twice a second, 4 px on a 460 px
    panel) or the window pages, not on every refresh."""
    edge_margin: float = 0.01
    """Room left and right of the window's samples, as a fraction of its span, so the
    now-line stays visible at the run's first and last step."""
    height: int = 170
    """Plot height in pixels: three plots a tab fit a 1000 px high window."""
    tick_size: float = 5.0
    """Diameter of an event tick on the plots (px)."""
    tick_rows: tuple[float, float] = (0.97, 0.75)
    """Heights of the top and the bottom row of event ticks, on a 0..1 scale over the
    plot: one row per kind, at the top, above the data."""
    min_span: float = 0.2
    """Least y range of a plot without a fixed one, so that a nearly flat series (a Q value
    that barely moves) gets several ticks instead of one."""
    padding: tuple[int, int, int, int] = (12, 24, 0, 0)
    """Top, right, bottom, left padding (px): room for the top tick label."""
    line_width: float = 1.5
    cursor_rgb: Rgb = (20, 20, 20)
    threshold_rgb: Rgb = (120, 120, 120)
    dash: tuple[float, ...] = (6.0, 4.0)
    """Dash pattern of thresholds and sensations (feelings are solid)."""
    panel_width: int = 460
    """Width of the plot panel docked on the right (px)."""
    controls_width: int = 360
    """Width of the timeline panel docked on the left (px)."""
    number_box_em: float = 5.5
    """Width of a slider's number box (em): viser's 3 em clips a default run's six-digit
    steps (149999 showed as .49999)."""


@dataclasses.dataclass(frozen=True)
class PlaybackStyle:
    """Timing of playback, plots and live following."""

    max_timeline_marks: int = 100
    """Deaths marked on the timeline slider, at most (the plots tick every kind of event)."""

    render_hz: float = 30.0
    """Scene updates per second of wall time while playing."""
    plot_hz: float = 8.0
    """Plot and readout refreshes per second while playing: enough to read, cheap to send."""
    speeds: tuple[float, ...] = (0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0)
    default_speed: float = 1.0
    follow_poll_seconds: float = 1.0
    """How often a live viewer checks status.json for new rows (it only reads files)."""
    appear_timeout_seconds: float = 60.0
    """How long `--follow` waits for a run folder that does not exist yet."""
