"""One construction floor of a seed: the plan (generated or a user's), its clutter and its
moving obstacles, drawn from independent per-layer streams of the seed (issue 23).

>>> layout = site_layout(7, SiteRecipe(floor=FloorParams()), robot_radius=0.2, dt=0.2)
>>> layout.plan      # the known plan: structure only (what the robot may know)
>>> layout.grid      # plan + clutter: the simulator's static map
>>> layout.discs     # workers, carts, dropped material (DiscSpec)
"""

from __future__ import annotations

from dataclasses import dataclass, field

from deconav.sim.clutter import ClutterLayer, ClutterParams, Item, Plan, lay_clutter
from deconav.sim.crowd import CrowdParams, drop_discs, drop_radii, moving_discs
from deconav.sim.grid import OccupancyGrid
from deconav.sim.sites import CROWD_TAG, FloorParams, Structure, draw_structure, layer_rng
from deconav.sim.world import DiscSpec

DOOR_KEEP_OUT = 0.6
"""No clutter in a door opening or this far (m) in front of it on either side."""


@dataclass
class SiteRecipe:
    """How a scenario draws its floors: a generated structure (``floor``) or the scenario's own
    map as the plan (``floor`` None), with clutter and moving layers (None: none)."""

    floor: FloorParams | None = None
    clutter: ClutterParams | None = field(default_factory=ClutterParams)
    crowd: CrowdParams | None = None

    @property
    def narrowest(self) -> float:
        return (self.clutter or ClutterParams()).narrowest_passage

    def check(self, source: str | None, robot_radius: float) -> None:
        """Raise :class:`~deconav.errors.ConfigError` naming ``source`` and the field."""
        cp = self.clutter or ClutterParams()
        cp.check(source, robot_radius)
        if self.floor is not None:
            self.floor.check(source, robot_radius, cp.narrowest_passage)
        if self.crowd is not None:
            self.crowd.check(source)


@dataclass
class SiteLayout:
    """One drawn floor."""

    seed: int
    plan: OccupancyGrid
    """The known plan: walls, columns, doors (a user's map as given)."""
    grid: OccupancyGrid
    """The plan with the static clutter: the simulator's map."""
    items: list[Item]
    drops: list[Item]
    discs: list[DiscSpec]
    """Workers, carts and the dropped material, for :class:`~deconav.sim.world.WorldSpec`."""
    structure: Structure | None
    attempt: int
    """Which clutter draw passed the checks (:data:`deconav.sim.clutter.MAX_ATTEMPTS`: none)."""


def prepare_plan(
    recipe: SiteRecipe,
    seed: int,
    robot_radius: float,
    user_plan: OccupancyGrid | None = None,
) -> tuple[Plan, Structure | None]:
    """The plan of floor ``seed`` prepared for clutter, and its structure: the generated one
    (doors kept clear of clutter), or ``user_plan`` as given (structure None)."""
    narrowest = recipe.narrowest
    if recipe.floor is None:
        if user_plan is None:
            raise ValueError("a recipe without a floor needs the user's plan")
        return Plan(user_plan, robot_radius, narrowest), None
    st = draw_structure(seed, recipe.floor, narrowest)
    keep = st.grid.occupied.copy()
    keep[:] = False
    X, Y = st.grid.cell_centers()
    for d in st.doors:
        lo, hi = d.lo - 0.1, d.hi + 0.1
        along, across = (X, Y) if d.axis == "x" else (Y, X)
        keep |= (along >= lo) & (along <= hi) & (abs(across - d.at) <= DOOR_KEEP_OUT + 0.1)
    return Plan(st.grid, robot_radius, narrowest, rooms=st.rooms, keep_out=keep), st


def site_layout(
    seed: int,
    recipe: SiteRecipe,
    robot_radius: float,
    dt: float,
    user_plan: OccupancyGrid | None = None,
    plan: Plan | None = None,
) -> SiteLayout:
    """Floor ``seed`` of ``recipe``: bitwise the same for the same arguments, whatever was
    drawn before.

    Args:
        seed: the layout seed (the episode seed), a whole number >= 0.
        recipe: the layers' parameters, checked with :meth:`SiteRecipe.check`.
        robot_radius: the robot's collision radius (drivable: clearance at least this).
        dt: the control period, for the workers' pauses (s).
        user_plan: the plan when the recipe has no ``floor`` (a user's map).
        plan: ``user_plan`` prepared with :class:`~deconav.sim.clutter.Plan`, if at hand (the
            same for every seed, so worth keeping).
    """
    structure = None
    if plan is None:
        plan, structure = prepare_plan(recipe, seed, robot_radius, user_plan)
    crowd_rng = layer_rng(seed, CROWD_TAG)
    crowd = recipe.crowd
    radii = drop_radii(crowd_rng, crowd) if crowd is not None else ()
    if recipe.clutter is not None:
        layer = lay_clutter(plan, seed, recipe.clutter, radii)
    else:
        layer = ClutterLayer(plan.grid, [], [], 0)
    discs: list[DiscSpec] = []
    if crowd is not None:
        spots = [(it.shapes[0]["center"][0], it.shapes[0]["center"][1], it.shapes[0]["radius"])
                 for it in layer.drops]  # fmt: skip
        discs = moving_discs(crowd_rng, layer.grid, crowd, dt) + drop_discs(crowd_rng, crowd, spots)
    return SiteLayout(
        seed, plan.grid, layer.grid, layer.items, layer.drops, discs, structure, layer.attempt
    )


def clutter_on(
    grid: OccupancyGrid,
    seed: int,
    clutter: ClutterParams | None = None,
    crowd: CrowdParams | None = None,
    robot_radius: float = 0.2,
    dt: float = 0.2,
) -> SiteLayout:
    """A user's own plan as it looks during construction: ``grid`` (a map_server map, a
    scenario's map) with the clutter layer and, if given, the moving layer of ``seed``.

    Args:
        grid: the plan; it is kept as given (``SiteLayout.plan``).
        seed: the layout seed (a whole number >= 0).
        clutter: the clutter layer's parameters (None: the defaults).
        crowd: the moving layer's parameters (None: no workers, carts or drops).
        robot_radius: the robot's collision radius, for the checks.
        dt: the control period, for the workers' pauses.
    """
    recipe = SiteRecipe(None, clutter or ClutterParams(), crowd)
    recipe.check(None, robot_radius)
    plan = Plan(grid, robot_radius, recipe.narrowest)
    return site_layout(int(seed), recipe, robot_radius, dt, plan=plan)
