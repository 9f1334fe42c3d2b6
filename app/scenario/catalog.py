"""Catalog of reference bearings (docs/model.md, section 8).

Only the geometry comes from the catalog: the masses, stiffnesses and dampings of the 5-DoF model
are those of the paper's bench unless the scenario gives them, because no public source gives them
per bearing.  Diameters quoted in inches by their data sets are converted exactly (1 in = 25.4 mm)
so that the fault orders match the published ones.
"""

from dataclasses import dataclass

INCH = 0.0254


@dataclass(frozen=True)
class CatalogBearing:
    designation: str
    description: str
    n_balls: int
    ball_diameter: float  # m
    pitch_diameter: float  # m
    contact_angle_deg: float = 0.0


_ENTRIES = (
    CatalogBearing("paper", "Bearing of Ruan, Li, Guehmann (Modelica 2021), Table 1", 9, 0.00794, 0.03932),
    CatalogBearing("6205", "SKF 6205-2RS JEM, CWRU drive end", 9, 0.3126 * INCH, 1.537 * INCH),
    CatalogBearing("6203", "SKF 6203-2RS JEM, CWRU fan end", 8, 0.2656 * INCH, 1.122 * INCH),
    CatalogBearing("6203-fag", "FAG 6203, Paderborn university data set", 8, 0.00675, 0.02855),
    CatalogBearing("uer204", "LDK UER204, XJTU-SY data set", 8, 0.00792, 0.03455),
    CatalogBearing("za-2115", "Rexnord ZA-2115, IMS data set", 16, 0.331 * INCH, 2.815 * INCH, 15.17),
    CatalogBearing("mfpt", "NICE bearing, MFPT data set", 8, 0.235 * INCH, 1.245 * INCH),
)

BEARING_CATALOG: dict[str, CatalogBearing] = {entry.designation: entry for entry in _ENTRIES}

_ALIASES = {"6205-2rs": "6205", "6203-2rs": "6203", "paderborn": "6203-fag", "ims": "za-2115"}


def lookup_bearing(designation: str) -> CatalogBearing:
    """Return the catalog entry for ``designation`` (case-insensitive, common aliases accepted).

    Raises
    ------
    KeyError
        With the list of known designations.
    """
    key = designation.strip().lower()
    key = _ALIASES.get(key, key)
    try:
        return BEARING_CATALOG[key]
    except KeyError:
        known = ", ".join(BEARING_CATALOG)
        raise KeyError(f"unknown bearing designation {designation!r}; known: {known}") from None
