"""The calibration in words: the recommended strapping of each sensor, and one line per fitted
sensor."""

from ..sensing.layout import DEFAULT_STRAPPING

#: The recommended strapping in words (the README's figure), per bone of
#: ``sensing.layout.DEFAULT_STRAPPING``: where on the limb the device lies, and the joint at the
#: bone's child end.
STRAPPING_PLACES = {
    "LeftForeArm": ("back of the left forearm", "hand"),
    "LeftArm": ("outer side of the left upper arm", "elbow"),
    "RightForeArm": ("back of the right forearm", "hand"),
    "RightArm": ("outer side of the right upper arm", "elbow"),
    "LeftLeg": ("outer side of the left shin", "foot"),
    "LeftUpLeg": ("outer side of the left thigh", "knee"),
    "RightLeg": ("outer side of the right shin", "foot"),
    "RightUpLeg": ("outer side of the right thigh", "knee"),
}
#: Per device kind: its name, its front end (+x), its rear end and its top face (+z).
DEVICE_PARTS = {"wiimote": ("Wii Remote", "IR end", "port end", "buttons"),
                "nunchuk": ("Nunchuk", "C/Z end", "cable end", "stick")}


def strapping_words(bone, device):
    """The recommended strapping of a ``device`` ("wiimote" | "nunchuk") on ``bone`` in words,
    from ``sensing.layout.DEFAULT_STRAPPING`` -> ``(device name, where, which way)``, e.g. ``("Wii
    Remote", "back of the left forearm", "buttons out, IR end toward the hand")``; None for a
    bone without a recommended strapping."""
    if bone not in STRAPPING_PLACES or bone not in DEFAULT_STRAPPING:
        return None
    where, child = STRAPPING_PLACES[bone]
    name, front, rear, top = DEVICE_PARTS[device]
    toward, _ = DEFAULT_STRAPPING[bone]
    return name, where, f"{top} out, {front if toward > 0 else rear} toward the {child}"


def format_fit(fit):
    """One line for a :class:`SensorFit`: mounting against the model's, residual."""
    head = f"{fit.name:<16} {fit.device:<8} on {fit.bone:<13}"
    if not fit.usable:
        return (f"{head} not calibrated (its bone does not move in the routine): the model's "
                "mounting kept")
    return (f"{head} turned {fit.turn_deg:+7.1f} deg about the limb, tilted "
            f"{fit.tilt_deg:5.1f} deg from the model's mounting; residual "
            f"{fit.residual_deg:4.1f} deg")
