"""Named real campuses: the authors' worlds rebuilt from the real map data.

The data is not part of the package: it is read at run time from :data:`REAL_DATA`, the
folder ``shared/maps`` beside the repository (README, "The real campus data"). A name
here resolves there; when the data is absent, loading it is a one-line :class:`MapError`.

``kaist``: the real KAIST folder (OSMnx roads, obstacles, 131 PoIs) in the authors' frame
and workzone (their lon/lat box: 1433.4 x 1539.6 m, origin at its lower-left corner; our
projection of that box matches their x = (lon - lon_min) * 89540 m, y = (lat - lat_min) *
111195 m to a few centimetres), its road net reduced to a spine like theirs (roads on
campus, the ring closed along the workzone edge, no dead ends, thinned to 9 km), the UGVs
starting at the stop nearest their start (579, 722), and 138 sensors (the 131 PoIs and 7
placed on building outlines, seeded).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from .model import MapError

REAL_DATA = Path(__file__).resolve().parents[3] / "shared" / "maps"
"""The real campus data: the folder ``shared/maps`` beside the repository."""


@dataclass(frozen=True)
class RealCampus:
    """A real campus built as the authors' world.

    Attributes:
        name: the map name ``load_map`` and ``--map`` take.
        source: the map folder or file, relative to :data:`REAL_DATA`.
        bounds: the workzone (lon_min, lat_min, lon_max, lat_max), degrees: the authors'
            box; its lower-left corner is the origin of the map's frame.
        ugv_reward_factor: the authors' f of the UGV reward on this campus.
        options: the ``MapOptions`` fields that make the authors' road net, start and
            sensor count; options given to ``load_map`` override them.
        authors: the authors' world, for ``garl-warp maps show`` (``Map.summary()`` keys).
    """

    name: str
    source: str
    bounds: tuple[float, float, float, float]
    ugv_reward_factor: float
    options: dict = field(default_factory=dict)
    authors: dict = field(default_factory=dict)

    @property
    def path(self) -> Path:
        return REAL_DATA / self.source


REAL: dict[str, RealCampus] = {
    "kaist": RealCampus(
        name="kaist",
        source="kaist",
        # The authors' KAIST configuration: lon_min, lat_min, lon_max, lat_max.
        bounds=(127.35479052760316, 36.362931695802445, 127.37079868566674, 36.376777883637985),
        ugv_reward_factor=3.0,
        options={"num_sensors": 138, "start": (579.0, 722.0), "campus_only": True,
                 "join_edge_cuts": True, "drop_dead_ends": True, "road_km": 9.0},
        authors={"name": "authors' KAIST", "width_m": 1433.4, "height_m": 1539.6, "stops": 79,
                 "edges": 84, "edge_median_m": "104-106", "road_km": 9.0, "sensors": 138,
                 "buildings": 85, "start": (579.0, 722.0)},
    ),
}
"""The named real campuses (module docstring)."""


def real_source(name: str) -> Path:
    """The data of the real campus ``name``; ``MapError`` in one line when it is absent."""
    campus = REAL[name]
    if not campus.path.exists():
        raise MapError(f"map {name!r} is built from the real {name.upper()} data, which is not "
                       f"at {campus.path} (the folder shared/maps beside the repository; see "
                       "the README, 'The real campus data')")
    return campus.path
