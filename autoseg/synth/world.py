"""A procedural world at a real-looking site: river valley, fields, woods, roads, a small town.

The world is defined by functions of UTM position plus vector features (roads, buildings, parking
lots), so it can be rasterised at any resolution over any north-up UTM grid
(:meth:`World.evaluate`). Everything is derived from a seed. Land cover is produced as synth
*materials* (finer than any class scheme: asphalt and roofs are both ``built`` but differ in
temperature and colour); :data:`MATERIAL_TO_DW` maps them to Dynamic World ids, from which
``autoseg.classes`` maps to CM-6 / crf7.

Default site: the Kentucky River valley below Frankfort, KY (UTM zone 16N, about 2.1 degrees east
of the zone's central meridian, so grid convergence is about 1.3 degrees).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np
import rasterio.features
import shapely
from affine import Affine
from pyproj import CRS, Transformer
from shapely.geometry import LineString, Polygon

from autoseg.synth.noise import fbm, fbm_grid, hash_unit, smoothstep

# --- materials -------------------------------------------------------------------------------
WATER, TREES, GRASS, WETLAND, CROPS, SHRUB, ROAD, BARE, ROOF, CONCRETE, GRAVEL = range(11)
MATERIAL_NAMES = (
    "water", "trees", "grass", "wetland", "crops", "shrub", "road", "bare", "roof", "concrete",
    "gravel",
)  # fmt: skip
NUM_MATERIALS = len(MATERIAL_NAMES)
# material -> Dynamic World id (0 water, 1 trees, 2 grass, 3 flooded_vegetation, 4 crops,
# 5 shrub_and_scrub, 6 built, 7 bare, 8 snow_and_ice)
MATERIAL_TO_DW = np.array([0, 1, 2, 3, 4, 5, 6, 7, 6, 6, 7], dtype=np.uint8)


def _noise(
    x: np.ndarray,
    y: np.ndarray,
    wavelength: float,
    seed: int,
    octaves: int = 4,
    min_wavelength: float = 0.0,
) -> np.ndarray:
    """:func:`~autoseg.synth.noise.fbm` at points, or its fast grid form on ``(1, W) x (H, 1)``."""
    x, y = np.asarray(x), np.asarray(y)
    if (
        x.ndim == 2
        and y.ndim == 2
        and x.shape[0] == 1
        and y.shape[1] == 1
        and min(x.size, y.size) > 1
    ):
        return fbm_grid(x[0], y[:, 0], wavelength, seed, octaves, min_wavelength=min_wavelength)
    return fbm(x, y, wavelength, seed, octaves=octaves, min_wavelength=min_wavelength)


@dataclass(frozen=True)
class Site:
    """Where the world is: a WGS84 anchor, its UTM zone and the local geoid undulation."""

    name: str = "kentucky-river-frankfort"
    lat: float = 38.2262
    lon: float = -84.8912
    geoid_height_m: float = -32.6  # GEOID18 undulation N near Frankfort, KY (h = H + N)
    river_level_m: float = 153.0  # orthometric (NAVD88-like) water surface at the anchor

    @property
    def utm_epsg(self) -> int:
        """EPSG code of the WGS84 / UTM zone of the anchor."""
        zone = int((self.lon + 180.0) // 6) + 1
        return (32600 if self.lat >= 0 else 32700) + zone

    @property
    def crs(self) -> CRS:
        """The UTM CRS of the site."""
        return CRS.from_epsg(self.utm_epsg)

    def origin_utm(self) -> tuple[float, float]:
        """UTM easting, northing of the anchor (the world's local origin)."""
        t = Transformer.from_crs(4326, self.utm_epsg, always_xy=True)
        e, n = t.transform(self.lon, self.lat)
        return float(e), float(n)


@dataclass(frozen=True)
class Building:
    """A rectangular building (local metres, angle in radians from local +x, height in m)."""

    cx: float
    cy: float
    length: float
    width: float
    angle: float
    height: float

    def polygon(self, e0: float, n0: float) -> Polygon:
        """The footprint in UTM coordinates."""
        c, s = np.cos(self.angle), np.sin(self.angle)
        hx, hy = self.length / 2, self.width / 2
        corners = [(-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy)]
        return Polygon(
            [(e0 + self.cx + c * a - s * b, n0 + self.cy + s * a + c * b) for a, b in corners]
        )


@dataclass
class WorldLayers:
    """A world rasterised on one UTM grid (arrays ``(rows, cols)``)."""

    material: np.ndarray  # uint8 material ids
    dem: np.ndarray  # float32 bare-earth orthometric height (water: its surface)
    dsm: np.ndarray  # float32 surface height (dem + trees, shrubs, buildings)
    thermal_offset: (
        np.ndarray
    )  # float32 K, world-tied temperature residual around the material mean
    transform: Affine
    crs: CRS

    @property
    def dw(self) -> np.ndarray:
        """Land cover in Dynamic World ids."""
        return MATERIAL_TO_DW[self.material]


@dataclass
class World:
    """The procedural world of one seed (see module docstring); build with :meth:`from_seed`."""

    seed: int
    site: Site
    origin: tuple[float, float]
    river_azimuth: float  # direction of the river axis, radians clockwise from grid north
    meanders: tuple[tuple[float, float, float], ...]  # (amplitude m, wavelength m, phase)
    river_width: float
    floodplain: float
    bluff_height: float
    parcel_angle: float
    parcel_size: tuple[float, float]
    town: tuple[float, float, float, float]  # s0, s1, t0, t1 in river coordinates
    roads: list[tuple[np.ndarray, float, int]] = field(
        default_factory=list
    )  # (xy local, width, material)
    buildings: list[Building] = field(default_factory=list)
    lots: list[np.ndarray] = field(default_factory=list)  # parking lot polygons, local xy
    ponds: list[tuple[float, float, float]] = field(default_factory=list)

    # --- construction ------------------------------------------------------------------------
    @classmethod
    def from_seed(cls, seed: int, site: Site | None = None, extent_m: float = 12000.0) -> World:
        """Draw a world from ``seed`` with vector features over an ``extent_m`` square."""
        site = site or Site()
        rng = np.random.default_rng(np.random.SeedSequence([seed, 7001]))
        world = cls(
            seed=seed,
            site=site,
            origin=site.origin_utm(),
            river_azimuth=np.deg2rad(330.0 + rng.uniform(-15, 15)),
            meanders=(
                (rng.uniform(180, 280), rng.uniform(2600, 3400), rng.uniform(0, 2 * np.pi)),
                (rng.uniform(40, 80), rng.uniform(800, 1100), rng.uniform(0, 2 * np.pi)),
            ),
            river_width=rng.uniform(85, 110),
            floodplain=rng.uniform(260, 360),
            bluff_height=rng.uniform(45, 65),
            parcel_angle=rng.uniform(0, np.pi / 2),
            parcel_size=(rng.uniform(160, 220), rng.uniform(110, 150)),
            town=(-150.0, 450.0, 75.0, 330.0),
        )
        world._add_roads(rng, extent_m)
        world._add_buildings(rng)
        world._add_ponds(rng, extent_m)
        return world

    def _river_point(self, s: np.ndarray, t: float | np.ndarray) -> np.ndarray:
        """Local xy of river coordinates (along-axis ``s``, offset ``t`` from the centreline)."""
        a = np.array([np.sin(self.river_azimuth), np.cos(self.river_azimuth)])
        n = np.array([a[1], -a[0]])
        tc = self.centreline(s)
        dtc = self.centreline_slope(s)
        norm = np.sqrt(1 + dtc * dtc)
        # unit normal of the centreline, in (s, t) then in xy
        ns, nt = -dtc / norm, 1 / norm
        ss = s + ns * t
        tt = tc + nt * t
        return ss[:, None] * a + tt[:, None] * n

    def _add_roads(self, rng: np.random.Generator, extent_m: float) -> None:
        half = extent_m / 2 + 500
        s = np.arange(-half, half, 40.0)
        bank = self.river_width / 2
        for side in (1, -1):  # a valley road on each side, on the floodplain
            self.roads.append(
                (self._river_point(s, side * (bank + 0.55 * self.floodplain)), 8.0, ROAD)
            )
        # cross roads from the valley roads up the bluffs, with a wandering heading
        for side in (1, -1):
            for s0 in np.arange(-half + rng.uniform(300, 900), half, rng.uniform(1300, 1800)):
                p = self._river_point(np.array([s0]), side * (bank + 0.55 * self.floodplain))[0]
                heading = self.river_azimuth + side * np.pi / 2 + rng.normal(0, 0.2)
                pts = [p]
                for _ in range(int(rng.uniform(3000, 6000) / 50)):
                    heading += rng.normal(0, 0.06)
                    pts.append(pts[-1] + 50 * np.array([np.sin(heading), np.cos(heading)]))
                self.roads.append((np.array(pts), 6.0, ROAD))
        # town streets: a grid in river coordinates
        s0, s1, t0, t1 = self.town
        for t in np.arange(t0 + 40, t1, 85.0):
            self.roads.append((self._river_point(np.arange(s0, s1 + 1, 20.0), bank + t), 7.0, ROAD))
        for sv in np.arange(s0, s1 + 1, 110.0):
            tt = np.arange(bank + 0.55 * self.floodplain - 5, bank + t1 + 1, 20.0)
            pts = np.concatenate([self._river_point(np.array([sv]), t) for t in tt])
            self.roads.append((pts, 7.0, ROAD))

    def _add_buildings(self, rng: np.random.Generator) -> None:
        s0, s1, t0, t1 = self.town
        bank = self.river_width / 2
        n_roads = len(self.roads)
        for idx in range(n_roads):
            pts, width, _ = self.roads[idx]
            seg = np.diff(pts, axis=0)
            seglen = np.hypot(seg[:, 0], seg[:, 1])
            cum = np.concatenate([[0], np.cumsum(seglen)])
            for dist in np.arange(15.0, cum[-1] - 15, 28.0):
                k = min(np.searchsorted(cum, dist) - 1, len(seg) - 1)
                p = pts[k] + seg[k] * (dist - cum[k]) / max(seglen[k], 1e-9)
                s_loc, t_loc = self.river_coords(p[0:1], p[1:2])
                in_town = s0 <= s_loc[0] <= s1 and t0 <= abs(t_loc[0]) - bank <= t1 + 60
                if rng.uniform() > (0.75 if in_town else 0.035):
                    continue
                angle = np.arctan2(seg[k, 1], seg[k, 0])
                big = rng.uniform() < (0.12 if in_town else 0.35)  # shops / barns
                length = rng.uniform(25, 45) if big else rng.uniform(10, 18)
                depth = rng.uniform(15, 25) if big else rng.uniform(8, 13)
                side = rng.choice([-1, 1])
                off = width / 2 + rng.uniform(8, 16) + depth / 2
                nrm = np.array([-np.sin(angle), np.cos(angle)]) * side
                c = p + nrm * off
                b = Building(
                    c[0],
                    c[1],
                    length,
                    depth,
                    angle,
                    rng.uniform(4, 7) if not big else rng.uniform(6, 10),
                )
                if self.is_water(np.array([c[0]]), np.array([c[1]]))[0]:
                    continue
                self.buildings.append(b)
                if big and in_town:  # a parking lot beside shops
                    lot_c = c + np.array([np.cos(angle), np.sin(angle)]) * (length / 2 + 14)
                    lot = Building(lot_c[0], lot_c[1], 24, depth + 6, angle, 0.0)
                    self.lots.append(np.asarray(lot.polygon(0.0, 0.0).exterior.coords))
                elif not in_town:  # a gravel driveway to the road
                    self.roads.append((np.array([p, c - nrm * depth / 2]), 3.5, GRAVEL))

    def _add_ponds(self, rng: np.random.Generator, extent_m: float) -> None:
        for _ in range(int(extent_m * extent_m / 4e6)):
            x, y = rng.uniform(-extent_m / 2, extent_m / 2, 2)
            s, t = self.river_coords(np.array([x]), np.array([y]))
            if (
                abs(t[0]) > self.river_width / 2 + self.floodplain + 700
            ):  # farm ponds on the uplands
                self.ponds.append((x, y, rng.uniform(18, 45)))

    # --- geometry of the river and valley ------------------------------------------------------
    def centreline(self, s: np.ndarray) -> np.ndarray:
        """Offset ``t`` of the river centreline at along-axis position ``s``."""
        return sum(a * np.sin(2 * np.pi * s / w + p) for a, w, p in self.meanders)

    def centreline_slope(self, s: np.ndarray) -> np.ndarray:
        """``d t / d s`` of the centreline."""
        return sum(a * 2 * np.pi / w * np.cos(2 * np.pi * s / w + p) for a, w, p in self.meanders)

    def river_coords(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Along-axis ``s`` and signed distance from the centreline (positive right of the axis)."""
        sa, ca = np.sin(self.river_azimuth), np.cos(self.river_azimuth)
        s = x * sa + y * ca
        t = x * ca - y * sa
        d = (t - self.centreline(s)) / np.sqrt(1 + self.centreline_slope(s) ** 2)
        return s, d

    def _bank(self, x: np.ndarray, y: np.ndarray, mw: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """``(s, distance beyond the bank)``: negative in the river, positive on land."""
        s, d = self.river_coords(x, y)
        half = self.river_width / 2 + 6.0 * _noise(
            x, y, 90.0, self.seed + 11, octaves=3, min_wavelength=mw
        )
        return s, np.abs(d) - half

    def is_water(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Whether local points ``(x, y)`` are open water (river or pond)."""
        _, dist = self._bank(x, y)
        water = dist < 0
        for px, py, r in self.ponds:
            water |= np.hypot(x - px, y - py) < r
        return water

    def ground(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Bare-earth orthometric height (hydro-flattened water surface) at local points."""
        s, dist = self._bank(x, y)
        return self._ground(x, y, s, dist)

    def _ground(
        self, x: np.ndarray, y: np.ndarray, s: np.ndarray, dist: np.ndarray, mw: float = 0.0
    ) -> np.ndarray:
        level = self.site.river_level_m - 2e-4 * s
        fp = self.floodplain * (
            1 + 0.25 * _noise(x, y, 2000.0, self.seed + 3, octaves=2, min_wavelength=mw)
        )
        bluff = smoothstep(fp, fp + 450.0, dist)
        hills = 18.0 * _noise(x, y, 1400.0, self.seed + 5, octaves=5, min_wavelength=mw)
        z = level + 2.2 * smoothstep(0.0, 25.0, dist) + self.bluff_height * bluff
        z = (
            z
            + hills * (0.12 + 0.88 * bluff)
            + 0.6 * _noise(x, y, 60.0, self.seed + 6, octaves=2, min_wavelength=mw)
        )
        return np.where(dist < 0, level, z)

    # --- rasterisation -----------------------------------------------------------------------
    def evaluate(
        self, transform: Affine, shape: tuple[int, int], block_rows: int = 512
    ) -> WorldLayers:
        """Rasterise the world on a north-up UTM grid of the site's zone.

        Args:
            transform: Affine transform of the grid (UTM metres, rasterio corner convention).
            shape: ``(rows, cols)``.
            block_rows: Rows evaluated at once (bounds the memory of the noise fields).

        Returns:
            The material, DEM, DSM and thermal-offset layers on that grid.
        """
        if transform.b != 0 or transform.d != 0 or transform.e >= 0:
            raise ValueError("World.evaluate needs a north-up grid (no rotation, negative y step)")
        rows, cols = shape
        e0, n0 = self.origin
        vec = self._rasterise_vectors(transform, shape)
        out = {k: np.empty(shape, np.float32) for k in ("dem", "height", "toff")}
        material = np.empty(shape, np.uint8)
        xs = (transform.c + transform.a * (np.arange(cols) + 0.5) - e0)[None, :]
        for r0 in range(0, rows, block_rows):
            r1 = min(rows, r0 + block_rows)
            ys = (transform.f + transform.e * (np.arange(r0, r1) + 0.5) - n0)[:, None]
            sl = slice(r0, r1)
            m, dem, height, toff = self._evaluate_block(
                xs, ys, vec["road"][sl], vec["building"][sl], vec["lot"][sl], transform.a
            )
            material[sl], out["dem"][sl], out["height"][sl], out["toff"][sl] = m, dem, height, toff
        # objects rise from the ground *inside* their footprint (their outermost pixels stay at
        # the ground): every raised surface point then carries the object's class, and the 1 m
        # staircase of a footprint stays a step on the ground instead of spikes on a wall
        res = transform.a
        height = out["height"] * crown_profile(material == TREES, res)
        for m in (ROOF, SHRUB):
            height *= inside_footprint(material == m, res)
        dsm = out["dem"] + height
        return WorldLayers(material, out["dem"], dsm, out["toff"], transform, self.site.crs)

    def _rasterise_vectors(
        self, transform: Affine, shape: tuple[int, int]
    ) -> dict[str, np.ndarray]:
        e0, n0 = self.origin
        rows, cols = shape
        bounds = shapely.box(
            transform.c - 50, transform.f + transform.e * rows - 50,
            transform.c + transform.a * cols + 50, transform.f + 50,
        )  # fmt: skip
        road_shapes = []
        for pts, width, mat in sorted(self.roads, key=lambda r: -r[1]):
            line = LineString(pts + np.array([e0, n0]))
            if line.intersects(bounds):
                road_shapes.append((line.buffer(width / 2, cap_style="flat"), mat + 1))
        road = self._burn(road_shapes, transform, shape)
        bshapes = []
        for i, b in enumerate(self.buildings):
            poly = b.polygon(e0, n0)
            if poly.intersects(bounds):
                bshapes.append((poly, i + 1))
        building = self._burn(bshapes, transform, shape, dtype=np.int32)
        lots = [(Polygon(p + np.array([e0, n0])), 1) for p in self.lots]
        lot = self._burn([s for s in lots if s[0].intersects(bounds)], transform, shape)
        return {"road": road, "building": building, "lot": lot}

    @staticmethod
    def _burn(
        shapes: list, transform: Affine, shape: tuple[int, int], dtype=np.uint8
    ) -> np.ndarray:
        if not shapes:
            return np.zeros(shape, dtype)
        return rasterio.features.rasterize(
            shapes, out_shape=shape, transform=transform, fill=0, dtype=dtype
        )

    def _evaluate_block(self, xs, ys, road, building, lot, res):
        seed = self.seed
        x, y = np.broadcast_arrays(xs, ys)
        mw = 2.0 * res  # band-limit noise fields to the grid
        s, dist = self._bank(xs, ys, mw)
        dem = self._ground(xs, ys, s, dist, mw)
        fp = self.floodplain
        bluff = smoothstep(fp - 50.0, fp + 250.0, dist) * (
            1 - smoothstep(fp + 500.0, fp + 900.0, dist)
        )

        # fields: a rotated parcel grid, each parcel one crop / pasture / plowed / scrub / woodlot
        ca, sa = np.cos(self.parcel_angle), np.sin(self.parcel_angle)
        u = (x * ca + y * sa) / self.parcel_size[0]
        v = (-x * sa + y * ca) / self.parcel_size[1]
        iu, iv = np.floor(u), np.floor(v)
        pick = hash_unit(iu, iv, seed + 21)
        material = np.select(
            [pick < 0.42, pick < 0.75, pick < 0.84, pick < 0.91],
            [CROPS, GRASS, BARE, SHRUB],
            default=TREES,
        ).astype(np.uint8)
        edge = np.minimum(np.minimum(u - iu, 1 - (u - iu)) * self.parcel_size[0],
                          np.minimum(v - iv, 1 - (v - iv)) * self.parcel_size[1])  # fmt: skip
        hedgerow = (edge < 3.0) & (hash_unit(iu, iv, seed + 22) < 0.45)
        material[hedgerow] = TREES

        # woods: noise patches, favoured on the bluffs; scrub at their margins
        forest = _noise(xs, ys, 420.0, seed + 31, octaves=5, min_wavelength=mw) + 2.2 * bluff
        material[forest > 1.0] = SHRUB
        material[forest > 1.25] = TREES
        # town: lawns with yard trees
        s0, s1, t0, t1 = self.town
        _, dsigned = self.river_coords(xs, ys)
        in_town = (
            (s >= s0)
            & (s <= s1)
            & (dsigned - self.river_width / 2 >= t0 - 40)
            & (dsigned - self.river_width / 2 <= t1 + 60)
        )
        material[in_town] = GRASS
        yard = _noise(xs, ys, 22.0, seed + 41, octaves=2, min_wavelength=mw)
        material[in_town & (yard > 1.3)] = TREES
        # riparian strip, wetland and gravel bars along the banks
        strip = 14.0 + 16.0 * _noise(xs, ys, 150.0, seed + 51, octaves=3, min_wavelength=mw)
        material[(dist >= 0) & (dist < strip)] = TREES
        bank_noise = _noise(xs, ys, 70.0, seed + 52, octaves=3, min_wavelength=mw)
        material[(dist >= 0) & (dist < 7) & (bank_noise > 1.0)] = WETLAND
        material[(dist >= -4) & (dist < 9) & (bank_noise < -1.2)] = GRAVEL
        # built: parking lots, roads (gravel driveways), buildings; then water over all
        material[lot > 0] = CONCRETE
        material[road > 0] = road[road > 0] - 1
        material[building > 0] = ROOF
        water = (dist < 0) & (material != GRAVEL)
        material[water] = WATER
        self._paint_ponds(xs, ys, material, dem)

        # heights above ground: canopy (crowns of a few metres on a smooth stand height), scrub,
        # crops, roofs; the crown profile at stand edges is applied on the whole grid (evaluate)
        canopy = 16.0 + 5.0 * _noise(xs, ys, 35.0, seed + 61, octaves=3, min_wavelength=mw)
        canopy = canopy + 1.2 * _noise(xs, ys, 7.0, seed + 62, octaves=2, min_wavelength=mw)
        height = np.zeros_like(dem)
        height = np.where(material == TREES, np.clip(canopy, 6.0, 28.0), height)
        height = np.where(material == SHRUB, 2.0, height)
        height = np.where(material == CROPS, 0.8, height)
        if self.buildings:
            bh = np.array([0.0] + [b.height for b in self.buildings])
            height = np.where(material == ROOF, bh[building], height)

        # world-tied thermal residual (K): texture, per-building roof offsets, cool shade east of
        # woods (not following class boundaries), soil moisture patches
        toff = self._thermal_offset(xs, ys, material, building, res, mw)
        return material, dem.astype(np.float32), height.astype(np.float32), toff.astype(np.float32)

    def _paint_ponds(
        self, xs: np.ndarray, ys: np.ndarray, material: np.ndarray, dem: np.ndarray
    ) -> None:
        """Paint ponds (water, flat surface 0.5 m below the rim) into a block, in place."""
        x1, y1 = xs[0], ys[:, 0]
        for px, py, r in self.ponds:
            cols = np.nonzero(np.abs(x1 - px) < r)[0]
            rows = np.nonzero(np.abs(y1 - py) < r)[0]
            if not len(cols) or not len(rows):
                continue
            win = (slice(rows[0], rows[-1] + 1), slice(cols[0], cols[-1] + 1))
            inside = np.hypot(xs[:, win[1]] - px, ys[win[0]] - py) < r
            material[win][inside] = WATER
            rim = self.ground(np.array([px + r]), np.array([py]))[0] - 0.5
            dem[win][inside] = np.minimum(dem[win][inside], rim)

    def _thermal_offset(self, xs, ys, material, building, res, mw) -> np.ndarray:
        """Temperature residual (K) around each material's mean: class means dominate.

        Texture of about :data:`TEXTURE_K` per material (a crown-scale and a patch-scale field);
        soil moisture patches (0.8 K, 120 m) and evening shade (down to -1.6 K within 12 m east
        of trees) that cross class boundaries; per-roof offsets of up to 2 K; water nearly
        uniform (a slow 0.25 K gradient, 0.05 K ripples).
        """
        seed = self.seed
        fine = _noise(xs, ys, 6.0, seed + 71, octaves=3, min_wavelength=mw)
        mid = _noise(xs, ys, 40.0, seed + 72, octaves=3, min_wavelength=mw)
        water = material == WATER
        toff = TEXTURE_K[material] * (0.6 * fine + 0.8 * mid)
        moisture = 0.8 * _noise(xs, ys, 120.0, seed + 73, octaves=2, min_wavelength=mw)
        slow = 0.25 * _noise(xs, ys, 600.0, seed + 75, octaves=2, min_wavelength=mw)
        toff += np.where(water, slow, moisture)
        if self.buildings:
            unit = hash_unit(np.arange(len(self.buildings)), 0, seed + 74)
            roof = np.concatenate([[0.0], 4.0 * (unit - 0.5)])
            toff += np.where(material == ROOF, roof[building], 0.0)
        # shade: open ground within ~12 m downwind (east) of trees is cooler (evening shadow)
        trees = (material == TREES).astype(np.float32)
        shade = np.zeros_like(trees)
        for metres in range(2, 14, 2):  # shifts of the canopy mask (vectorised, not per pixel)
            k = int(round(metres / res))
            if 0 < k < trees.shape[1]:
                shade[:, k:] = np.maximum(shade[:, k:], trees[:, :-k] * (1 - metres / 16))
        toff -= 1.6 * shade * (material != TREES) * ~water
        return toff


def _edge_distance(mask: np.ndarray, res: float) -> np.ndarray:
    """Distance (m) from each mask pixel centre to the nearest pixel centre outside the mask."""
    return cv2.distanceTransform(mask.astype(np.uint8), cv2.DIST_L2, 5) * np.float32(res)


def crown_profile(trees: np.ndarray, res: float, radius_m: float = 4.0) -> np.ndarray:
    """Fraction of the stand height reached at each tree pixel: rounded crowns at stand edges.

    A tree pixel at distance ``d`` from the nearest non-tree pixel centre gets ``smoothstep(t)``
    with ``t = (d - res) / radius_m`` (clipped to 0..1): the outermost tree pixels stay at the
    ground and the crown rises with a rounded flank to the stand height ``radius_m`` further
    in. With a wall at the mask edge, the 1 m staircase of the tree mask, seen on the wall by
    an oblique camera, renders as vertical spikes ("curtains") in the truth labels and frames;
    rising inside the mask, every raised surface point is a tree point. Non-tree pixels get 1.

    Args:
        trees: boolean tree mask ``(rows, cols)``.
        res: pixel size, metres.
        radius_m: horizontal distance over which the crown rises to the stand height.
    """
    if not trees.any():
        return np.ones(trees.shape, np.float32)
    t = np.clip((_edge_distance(trees, res) - res) / radius_m, 0.0, 1.0)
    return np.where(trees, t * t * (3.0 - 2.0 * t), 1.0).astype(np.float32)


def inside_footprint(mask: np.ndarray, res: float) -> np.ndarray:
    """0 on the outermost pixels of ``mask``, 1 elsewhere: walls rise inside the footprint."""
    if not mask.any():
        return np.ones(mask.shape, np.float32)
    return np.where(mask & (_edge_distance(mask, res) <= 1.01 * res), 0.0, 1.0).astype(np.float32)


# Texture amplitude (K) per material and mean temperature (deg C) on a clear evening just after
# sunset: water and paved surfaces keep the day's heat, grass cools fastest, canopies stay near
# air temperature (warmer than grass), bare soil in between, roofs cool radiatively (cold). Class
# contrast (several K) dominates the texture (a few tenths of a K), as in aerial LWIR surveys.
TEXTURE_K = np.array([0.05, 0.7, 0.45, 0.6, 0.5, 0.6, 0.3, 0.6, 0.25, 0.3, 0.4])
MEAN_TEMPERATURE_C = np.array([18.0, 14.0, 8.0, 11.0, 10.0, 11.5, 21.0, 12.5, 5.0, 17.5, 15.0])
