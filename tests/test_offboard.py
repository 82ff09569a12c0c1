"""SET_POSITION_TARGET_* parsing: every type_mask combination, frames, refusals (PX4 rules)."""

from __future__ import annotations

import itertools
import math

import pytest
from pymavlink.dialects.v20 import common as M

from autopilot.guidance import offboard as ob
from sil_contract import frames

HOME = (47.397742, 8.545594, 488.0)


def local(mask, frame=M.MAV_FRAME_LOCAL_NED, x=1.0, y=2.0, z=-3.0, v=(0.5, -0.5, 0.1),
          a=(0.1, 0.2, 0.3), yaw=0.5, rate=0.2):
    return M.MAVLink_set_position_target_local_ned_message(0, 1, 1, frame, mask, x, y, z, *v, *a, yaw, rate)


GROUPS = [(0x007, "pos"), (0x038, "vel"), (0x1C0, "acc"), (0x400, "yaw"), (0x800, "yaw_rate")]


@pytest.mark.parametrize("used", [c for n in range(1, 6) for c in itertools.combinations(GROUPS, n)])
def test_every_combination_of_fields_is_taken_field_by_field(used):
    mask = 0xDFF  # everything ignored (force bit clear)
    for bits, _ in used:
        mask &= ~bits
    t = ob.parse_local(local(mask), (0.0, 0.0, 0.0), 0.0)
    names = {n for _, n in used}
    assert (t.pos == frames.ned_to_nwu((1.0, 2.0, -3.0))) == ("pos" in names)
    assert (t.pos == (None,) * 3) == ("pos" not in names)
    assert (t.vel != (None,) * 3) == ("vel" in names)
    assert (t.acc != (None,) * 3) == ("acc" in names)
    assert (t.yaw == pytest.approx(-0.5)) if "yaw" in names else t.yaw is None
    assert (t.yaw_rate == pytest.approx(-0.2)) if "yaw_rate" in names else t.yaw_rate is None


def test_single_axes_are_independent():
    t = ob.parse_local(local(0xDFF & ~0x004 & ~0x008), (0.0, 0.0, 0.0), 0.0)  # z position, vx
    assert t.pos == (None, None, 3.0) and t.vel == (0.5, None, None)


def test_mavsdk_masks():
    assert ob.parse_local(local(0x9F8), (0, 0, 0), 0).vel == (None,) * 3  # position + yaw
    t = ob.parse_local(local(0x9C7), (0, 0, 0), 0)  # velocity + yaw
    assert t.pos == (None,) * 3 and t.vel == pytest.approx((0.5, 0.5, -0.1))
    t = ob.parse_local(local(0x5C7, frame=M.MAV_FRAME_BODY_NED), (0, 0, 0), 0)  # body velocity + yaw rate
    assert t.vel == pytest.approx((0.5, 0.5, -0.1)) and t.yaw is None


def test_body_ned_rotates_by_heading_and_offsets_position():
    psi = frames.yaw_ned_to_paper(math.pi / 2)  # facing east
    t = ob.parse_local(local(0xDF8 & ~0x038, frame=M.MAV_FRAME_BODY_NED, x=2.0, y=0.0, z=0.0,
                             v=(1.0, 0.0, 0.0)), (10.0, 5.0, 2.0), psi)
    assert t.pos == pytest.approx((10.0, 3.0, 2.0))  # 2 m ahead = 2 m east = -y NWU
    assert t.vel == pytest.approx((0.0, -1.0, 0.0))


@pytest.mark.parametrize("msg,why", [
    (local(0xDFF), "every field ignored"),
    (local(0x9F8 | 0x200), "force"),
    (local(0x1000 | 0x9F8), "special"),
    (local(0x9F8, x=math.nan), "non-finite"),
    (local(0x9C7, v=(math.inf, 0, 0)), "non-finite"),
    (local(0x9F8, frame=M.MAV_FRAME_LOCAL_OFFSET_NED), "frame 7"),
    (local(0x9F8, frame=M.MAV_FRAME_BODY_OFFSET_NED), "frame 9"),
])
def test_refusals_say_why(msg, why):
    with pytest.raises(ob.SetpointError, match=why):
        ob.parse_local(msg, (0, 0, 0), 0)


def test_nan_in_an_ignored_field_is_fine():
    t = ob.parse_local(local(0x9F8, v=(math.nan,) * 3), (0, 0, 0), 0)
    assert t.vel == (None,) * 3


def test_global_int_amsl_and_relative_altitude():
    lat, lon, _ = frames.ned_to_geodetic(HOME, (3.0, 4.0, 0.0))
    for frame, alt, z in ((M.MAV_FRAME_GLOBAL_INT, 493.0, 5.0), (M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 2.0, 3.0)):
        msg = M.MAVLink_set_position_target_global_int_message(
            0, 1, 1, frame, 0x9F8, int(round(lat * 1e7)), int(round(lon * 1e7)), alt, 0, 0, 0, 0, 0, 0, 0.0, 0)
        t = ob.parse_global(msg, HOME, home_z=1.0)
        assert t.pos == pytest.approx((3.0, -4.0, z), abs=0.02)
    bad = M.MAVLink_set_position_target_global_int_message(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0x9F8, 0, 0, 0,
                                                           0, 0, 0, 0, 0, 0, 0, 0)
    with pytest.raises(ob.SetpointError):
        ob.parse_global(bad, HOME, 0.0)
