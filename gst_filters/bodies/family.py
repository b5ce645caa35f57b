"""The body family: the figures a model for any body is learned from.

Fifteen bodies on the sample topology spanning the figures of adult women
customers: heights 152-185 cm, the hip from 5 cm under the bust to 24 cm
over it, the waist from 25 cm under the bust to 3 cm over it.  The three
sample bodies (banana, the standard; pear; apple) are among them, made from
their figure-type presets (:data:`gst_filters.bodies.anny.PRESETS`); the
others are made from their measurements alone
(:func:`gst_filters.bodies.make.make_body`).  ``gst body build-samples``
bakes them into ``sample_projects/bodies/``.
"""

from __future__ import annotations

__all__ = ["FAMILY", "FAMILY_NAMES"]

#: name -> (description, target measurements in cm: height, bust, waist, hip)
FAMILY: dict[str, tuple[str, dict[str, float]]] = {
    "petite": ("short straight figure", {"height": 152.0, "bust": 82.0, "waist": 66.0, "hip": 88.0}),
    "petite_pear": ("short, hip 22 cm over the bust", {"height": 155.0, "bust": 84.0, "waist": 68.0, "hip": 106.0}),
    "petite_round": (
        "short, waist over the bust",
        {"height": 154.0, "bust": 96.0, "waist": 99.0, "hip": 100.0},
    ),
    "average": ("middle height, full hip", {"height": 160.0, "bust": 92.0, "waist": 78.0, "hip": 100.0}),
    "slim": ("slender straight figure", {"height": 170.0, "bust": 80.0, "waist": 62.0, "hip": 84.0}),
    "hourglass": ("waist 25 cm under the bust", {"height": 168.0, "bust": 100.0, "waist": 75.0, "hip": 104.0}),
    "inverted": (
        "inverted triangle: hip 5 cm under the bust",
        {"height": 172.0, "bust": 102.0, "waist": 82.0, "hip": 97.0},
    ),
    "plus": ("full figure", {"height": 168.0, "bust": 112.0, "waist": 100.0, "hip": 120.0}),
    "plus_pear": (
        "full figure, hip 24 cm over the bust",
        {"height": 162.0, "bust": 104.0, "waist": 90.0, "hip": 128.0},
    ),
    "tall": ("tall straight figure", {"height": 182.0, "bust": 90.0, "waist": 72.0, "hip": 97.0}),
    "tall_pear": ("tall, hip 23 cm over the bust", {"height": 185.0, "bust": 92.0, "waist": 72.0, "hip": 115.0}),
    "tall_round": ("tall, waist over the bust", {"height": 178.0, "bust": 104.0, "waist": 106.0, "hip": 102.0}),
}

#: every family body, the three sample bodies first (banana is the standard)
FAMILY_NAMES: tuple[str, ...] = ("banana", "pear", "apple") + tuple(FAMILY)
