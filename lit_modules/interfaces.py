"""The model interfaces and what each can do, declared once.

Behaviour that depends on the kind of model (which inputs it takes, whether it can be
served or trained, whether it has actor slots to diagnose, whether its batches need
images) is read from these capability flags, never from comparing names. The model
classes bind themselves to an interface with :func:`lit_modules.models.register_model`.
"""

from __future__ import annotations

from dataclasses import dataclass

from lit_modules.errors import ConfigError

WAYPOINT_TERMS = frozenset({"wp", "fwd"})
# The paper's L_dist also names a latent term (λ_lat = 0 in every row); the teacher
# export carries waypoints only, so the project has no latent term.
TEACHER_TERMS = frozenset({"wpd", "final", "fwdT"})
SIDECAR_TERMS = frozenset({"obj", "attr", "sel", "dyn"})


@dataclass(frozen=True)
class Interface:
    """Capabilities of one model interface.

    Args:
        name: the ``model.config.interface`` value.
        deployable: takes only the inputs group (RGB, ego state, command, target point),
            so it may be served and evaluated as a camera-first system.
        has_slots: predicts actor slots, scores and futures (the student interface).
        trainable: has parameters to fit.
        looks_at_cameras: reads ``images``; the others get black images, never decoded.
        privileged_keys: sidecar keys it takes as inputs (non-deployable diagnostics).
        loss_terms: the loss terms it provides; a positive λ on any other is refused.
    """

    name: str
    deployable: bool
    has_slots: bool = False
    trainable: bool = True
    looks_at_cameras: bool = True
    privileged_keys: tuple[str, ...] = ()
    loss_terms: frozenset[str] = WAYPOINT_TERMS


_ACTOR_TABLE = ("actors", "actor_class", "actor_mask")
_LIGHTS = ("lights", "light_mask")
_ROUTE = ("route", "route_mask", "route_scalars")
INTERFACES: dict[str, Interface] = {
    i.name: i
    for i in (
        Interface("plain", True, loss_terms=WAYPOINT_TERMS | TEACHER_TERMS),
        Interface(
            "student",
            True,
            has_slots=True,
            loss_terms=WAYPOINT_TERMS | TEACHER_TERMS | SIDECAR_TERMS,
        ),
        # The privileged scene state: road users, traffic lights and the route ahead.
        Interface(
            "sim_state",
            False,
            looks_at_cameras=False,
            privileged_keys=(*_ACTOR_TABLE, *_LIGHTS, *_ROUTE),
        ),
        # The paper's definition: road users only.
        Interface("sim_state_ru", False, looks_at_cameras=False, privileged_keys=_ACTOR_TABLE),
        Interface(
            "sim_state_dyn",
            False,
            looks_at_cameras=False,
            privileged_keys=(
                *_ACTOR_TABLE,
                "actor_future",
                "actor_future_mask",
                *_LIGHTS,
                *_ROUTE,
            ),
        ),
        Interface(
            "oracle", False, looks_at_cameras=False, privileged_keys=(*_ACTOR_TABLE, "selected")
        ),
        Interface("ego_status", True, looks_at_cameras=False),
        Interface(
            "const_vel", True, trainable=False, looks_at_cameras=False, loss_terms=frozenset()
        ),
    )
}


def get_interface(name: str) -> Interface:
    if name not in INTERFACES:
        raise ConfigError(f"unknown interface {name!r}; choose one of {', '.join(INTERFACES)}")
    return INTERFACES[name]
