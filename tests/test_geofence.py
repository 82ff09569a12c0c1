"""Geofence shapes, and PX4's per-shape check of a loaded fence against home and the vehicle's
position (pure: no I/O). The end-to-end upload of MAVSDK's own example is in
``test_client_mavsdk_plugins.py``."""

from __future__ import annotations

from dataclasses import replace
from types import SimpleNamespace

import pytest

from autopilot.guidance import geofence as gf
from autopilot.guidance.commander import Commander
from autopilot.guidance.failsafe import Action, Failsafes, FailsafeSettings
from autopilot.guidance.modes import Mode
from autopilot.guidance.types import Critical
from autopilot.params.spec import values_to
from autopilot.params.table import BY_NAME

HOME = (47.397742, 8.545594, 488.0)
HOME_TEXT = "Geofence invalid, doesn't contain Home position"
POSITION_TEXT = "Geofence invalid, doesn't contain current vehicle position"


def item(seq, command, lat, lon, p1=0.0, frame=gf.F_GLOBAL_INT):
    return SimpleNamespace(seq=seq, command=command, frame=frame, param1=p1,
                           x=round(lat * 1e7), y=round(lon * 1e7), z=0.0)


def example_items(half=0.0001):
    """What MAVSDK's ``geofence.py`` example uploads: an inclusion square of +-0.0001 deg
    around home and ``Circle(Point(0, 0), 0, FenceType.INCLUSION)``."""
    lat, lon = HOME[0], HOME[1]
    corners = [(lat - half, lon - half), (lat + half, lon - half), (lat + half, lon + half),
               (lat - half, lon + half)]
    items = [item(i, gf.FENCE_POLYGON_INCLUSION, a, o, p1=4) for i, (a, o) in enumerate(corners)]
    return items + [item(4, gf.FENCE_CIRCLE_INCLUSION, 0.0, 0.0, p1=0.0)]


def test_a_radius_0_circle_is_accepted_and_contains_nothing_not_even_its_centre():
    fence = gf.fence_from_items(example_items(), HOME)
    assert len(fence.polygons) == 1 and len(fence.circles) == 1
    assert fence.circles[0].radius == 0.0 and fence.circles[0].inclusion
    c = gf.Circle(True, (1.0, 2.0), 0.0)
    assert not c.contains(1.0, 2.0)
    r = gf.Circle(True, (0.0, 0.0), 3.0)  # strictly closer than the radius, as PX4's d^2 < r^2
    assert r.contains(2.99, 0.0) and not r.contains(3.0, 0.0)


@pytest.mark.parametrize("radius", [-1.0, float("nan"), float("inf"), float("-inf")])
def test_a_negative_or_not_finite_radius_is_still_refused_naming_param1(radius):
    with pytest.raises(gf.FenceError) as e:
        gf.fence_from_items([item(0, gf.FENCE_CIRCLE_EXCLUSION, *HOME[:2], p1=radius)], HOME)
    assert e.value.param == 1 and e.value.seq == 0 and "radius" in str(e.value)


def test_screen_discards_the_radius_0_inclusion_circle_and_keeps_the_polygon():
    fence = gf.fence_from_items(example_items(), HOME)
    kept, texts = gf.screen(fence, (0.0, 0.0, 0.0))
    assert kept.polygons == fence.polygons and kept.circles == ()
    assert texts == (f"{HOME_TEXT} (inclusion circle 1 discarded)",)
    # the polygon is enforced: ~11 m north of home is outside it, home is not
    assert kept.violation(0.0, 0.0) is None
    assert kept.violation(12.0, 0.0) == "outside inclusion polygon 1"


def test_screen_judges_each_shape_on_its_own():
    square = gf.Polygon(True, ((10.0, 10.0), (10.0, -10.0), (-10.0, -10.0), (-10.0, 10.0)))
    far = gf.Polygon(True, ((100.0, 0.0), (110.0, 0.0), (105.0, 5.0)))  # does not contain home
    over_home = gf.Circle(False, (1.0, 0.0), 2.0)  # exclusion containing home
    aside = gf.Circle(False, (5.0, 5.0), 1.0)  # exclusion away from home
    fence = gf.Fence((square, far), (over_home, aside), return_point=(3.0, 3.0))
    kept, texts = gf.screen(fence, (0.0, 0.0, 0.0))
    assert kept == gf.Fence((square,), (aside,), (3.0, 3.0))
    assert texts == (f"{HOME_TEXT} (inclusion polygon 2 discarded)",
                     f"{HOME_TEXT} (exclusion circle 1 discarded)")
    # unknown home: nothing checked, everything kept (PX4 checks home only when valid)
    assert gf.screen(fence, None) == (fence, ())


def test_screen_against_the_vehicle_position_too_with_both_texts_when_both_fail():
    square = gf.Polygon(True, ((10.0, 10.0), (10.0, -10.0), (-10.0, -10.0), (-10.0, 10.0)))
    circle = gf.Circle(True, (0.0, 0.0), 3.0)  # contains home, not the vehicle 5 m north
    ring = gf.Circle(True, (20.0, 0.0), 1.0)  # contains neither
    kept, texts = gf.screen(gf.Fence((square,), (circle, ring)), (0.0, 0.0, 0.0), (5.0, 0.0, 2.0))
    assert kept == gf.Fence((square,), ())
    assert texts == (f"{POSITION_TEXT} (inclusion circle 1 discarded)",
                     f"{HOME_TEXT} (inclusion circle 2 discarded)",
                     f"{POSITION_TEXT} (inclusion circle 2 discarded)")


def test_failsafes_enforce_only_the_kept_shapes_and_skip_the_position_without_a_fence_action():
    circle = gf.Circle(True, (0.0, 0.0), 3.0)
    fence = gf.Fence((), (circle,))
    fs = Failsafes()
    assert fs.set_fence(fence, (0.0, 0.0, 0.0), (5.0, 0.0, 2.0)) == \
        (f"{POSITION_TEXT} (inclusion circle 1 discarded)",)
    assert fs.fence == fence and fs.fence_active.empty  # stored as uploaded, nothing enforced
    assert fs.fence_violation((50.0, 0.0, 2.0), (0.0, 0.0, 0.0)) is None
    fs.settings = replace(fs.settings, fence_action=Action.NONE)  # PX4: no action, no position check
    assert fs.set_fence(fence, (0.0, 0.0, 0.0), (5.0, 0.0, 2.0)) == ()
    assert fs.fence_active == fence
    assert fs.fence_violation((5.0, 0.0, 2.0), (0.0, 0.0, 0.0)) == "outside inclusion circle 1"
    # a new home (arming) re-screens the uploaded fence, not what was kept before
    assert fs.check_fence_home((10.0, 0.0, 0.0)) == (f"{HOME_TEXT} (inclusion circle 1 discarded)",)
    assert fs.fence_active.empty
    assert fs.check_fence_home((1.0, 0.0, 0.0)) == () and fs.fence_active == fence


def commander(**params) -> Commander:
    defaults = {name: p.default for name, p in BY_NAME.items() if p.default is not None}
    return Commander(failsafe=values_to(FailsafeSettings(), {**defaults, **params}))


def at(x: float, z: float) -> tuple:
    return (x, 0.0, 0.0, 0.0, z, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def test_the_commander_reports_discarded_shapes_as_critical_and_breaches_the_polygon():
    c = commander()
    c.on_state(0.0, at(0.0, 0.0), True)  # home here
    c.set_geofence(gf.fence_from_items(example_items(), HOME))
    assert c.events == [f"{HOME_TEXT} (inclusion circle 1 discarded)"]
    assert all(isinstance(e, Critical) for e in c.events)
    c.drain()
    c.arm()  # arming re-screens against the new home: the same circle again
    assert [e for e in c.events if isinstance(e, Critical)] == [f"{HOME_TEXT} (inclusion circle 1 discarded)"]
    c.on_state(1.0, at(0.0, 2.0), False)
    c.set_mode(Mode.LOITER)
    c.update(0.004)
    assert c.mode is Mode.LOITER
    c.on_state(2.0, at(12.0, 2.0), False)  # ~11 m north is outside the example's square
    c.update(0.004)
    assert any(e.startswith("Geofence breached (outside inclusion polygon 1)") for e in c.events)


def test_an_upload_in_flight_is_screened_against_the_vehicle_position():
    c = commander()
    c.on_state(0.0, at(0.0, 0.0), True)
    c.arm()
    c.on_state(1.0, at(5.0, 2.0), False)  # 5 m north, in the air
    c.drain()
    circle = [item(0, gf.FENCE_CIRCLE_INCLUSION, *HOME[:2], p1=3.0)]  # home inside, vehicle not
    c.set_geofence(gf.fence_from_items(circle, HOME))
    assert c.events == [f"{POSITION_TEXT} (inclusion circle 1 discarded)"]
    assert c.failsafes.fence_active.empty
