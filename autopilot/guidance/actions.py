"""What a failsafe decision does to the commander: a mode, a warning, or motors off.

:meth:`Failsafes.update <autopilot.guidance.failsafe.Failsafes.update>` decides, once per
step; :func:`carry_out` acts on the winner and reports every other trigger that fired.
The mode a failsafe action flies is the task of that mode, entered as a mode request would
(PX4's failsafe modes are its ordinary modes).
"""

from __future__ import annotations

from autopilot.guidance.failsafe import Decision, Trigger
from autopilot.guidance.failsafe_params import RANK, Action
from autopilot.guidance.modes import Mode

_MANUAL_ACTION = {Action.POSCTL: Mode.POSCTL, Action.ALTCTL: Mode.ALTCTL, Action.STABILIZED: Mode.STABILIZED}
_MODE_ACTION = {Action.HOLD: Mode.LOITER, Action.RTL: Mode.RTL, Action.LAND: Mode.LAND}


def carry_out(cmd, decision: Decision) -> None:
    """The step's failsafe decision: its winner acted on, every other trigger that fired
    reported (in row order)."""
    for trigger in decision.fired:
        if trigger is decision.winner:
            act(cmd, decision.act)
        elif trigger.action is not Action.NONE:
            cmd.event(trigger.reason)


def act(cmd, trigger: Trigger) -> None:
    """Carry out a failsafe's action: a mode, a warning, or motors off."""
    action, why = trigger.action, trigger.reason
    if action is Action.NONE:
        return
    if action is Action.WARN:
        cmd.event(why)
        return
    lost = cmd.failsafes.rotor_lost
    if lost and RANK[action] < RANK[Action.LAND]:  # three rotors: nothing but landing, or less
        cmd.event(f"{why}: ignored, motor {lost} failed, landing")
        return
    cmd.failsafe_active = True
    if action in (Action.TERMINATE, Action.DISARM):  # motors off, the vehicle falls
        cmd.armed = False
        cmd.task.leave(cmd)
        if action is Action.TERMINATE:
            cmd.terminated = True
            cmd.mode = Mode.TERMINATION
        cmd.event(f"{why}, " + ("flight terminated" if action is Action.TERMINATE else "disarmed"))
        cmd.after_disarm()
        return
    if action is Action.DESCEND:  # no position: a level descent, reported AUTO.LAND
        cmd.switch(Mode.LAND, f"{why}, descending: Mode AUTO.LAND")
        cmd.task.level = True
        return
    if action in _MANUAL_ACTION:
        if cmd.manual_alive(None) and not cmd.failsafes.manual_lost:
            mode = _MANUAL_ACTION[action]
            if cmd.mode is not mode:
                cmd.switch(mode)
            cmd.event(f"{why}, Mode {mode.px4_name}")
            return
        # no sticks: the manual-control loss action (PX4's mode fallback)
        act(cmd, Trigger(cmd.failsafes.settings.rc_loss_action, f"{why}, no manual control"))
        return
    target = _MODE_ACTION[action]
    if target is Mode.RTL and cmd.home is None:
        target = Mode.LAND
    if cmd.mode is not target:
        cmd.switch(target)
        if trigger.timed:
            cmd.task.failsafe_since = cmd.t  # the hold lands after SIL_OBL_LAND_T
    cmd.event(f"{why}, Mode {target.px4_name}")
