"""Procedural albedo of the city's surfaces (vectorised over points, numpy, RGB in [0, 1]).

The textures carry detail down to the size of one Gaussian (asphalt grain, paving joints, lane
markings, windows, solar panels ...): the localizer's photometric loss needs gradients at the
image scale, which a flat colour would not give.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .noise import cell_random, fbm, stripe, value_noise

if TYPE_CHECKING:  # pragma: no cover
    from .city import Building, CityLayout

BLOCK_BUILDINGS, BLOCK_PARKING, BLOCK_PARK = 0, 1, 2

LANE_WIDTH = 2.75  # the dashed lane line sits this far from the centre line
DASH_PERIOD, DASH_LENGTH = 9.0, 3.0
STALL_WIDTH, STALL_DEPTH, AISLE_WIDTH = 2.6, 5.2, 6.0
PARKING_INSET = 2.0


def _rgb(r: float, g: float, b: float) -> np.ndarray:
    return np.array([r, g, b])


def _mix(a: np.ndarray, b: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Blend ``[n, 3]`` colours (or ``[3]``) by weights ``t`` ``[n]``."""
    return a * (1.0 - t[:, None]) + b * t[:, None]


def asphalt(x: np.ndarray, y: np.ndarray, seed: int, base: float = 0.27) -> np.ndarray:
    """Grey asphalt ``[n, 3]``: patches, grain and dark stains."""
    grey = base + 0.05 * fbm(x, y, 0.12, 3, seed) + 0.07 * (value_noise(x, y, 3.1, seed + 1) - 0.5) + 0.05 * fbm(x, y, 0.9, 2, seed + 2)
    stains = np.clip((value_noise(x, y, 0.35, seed + 3) - 0.78) * 3.0, 0.0, 0.6)  # oil stains, repairs
    grey = grey * (1.0 - 0.5 * stains)
    return grey[:, None] * _rgb(1.0, 1.0, 1.04)


def grass(x: np.ndarray, y: np.ndarray, seed: int) -> np.ndarray:
    """Lawn ``[n, 3]``: lush/dry patches, mowing stripes, fine grain."""
    lush = _rgb(0.27, 0.43, 0.15)
    dry = _rgb(0.47, 0.44, 0.25)
    dryness = np.clip((fbm(x, y, 0.045, 3, seed) + 0.05) * 3.0, 0.0, 1.0)
    colour = _mix(np.broadcast_to(lush, (len(x), 3)), dry, dryness)
    brightness = 1.0 + 0.25 * fbm(x, y, 0.2, 3, seed + 1) + 0.22 * (value_noise(x, y, 2.7, seed + 2) - 0.5)
    brightness += np.where(stripe(x + 0.3 * y, 6.0, 3.0), 0.06, -0.06)  # mowing stripes
    return colour * brightness[:, None]


def paving(x: np.ndarray, y: np.ndarray, seed: int) -> np.ndarray:
    """Plaza paving ``[n, 3]``: 1 x 0.5 m stones of varying tone in a running bond, dark joints."""
    row = np.floor(y / 0.5)
    shifted = x + 0.5 * np.mod(row, 2)  # running bond
    tone = cell_random(shifted, y, 1.0, 0.5, seed)
    colour = _mix(np.broadcast_to(_rgb(0.58, 0.53, 0.47), (len(x), 3)), _rgb(0.70, 0.62, 0.55), tone)
    joint = stripe(shifted, 1.0, 0.12) | stripe(y, 0.5, 0.08)
    colour = np.where(joint[:, None], colour * 0.7, colour)
    return colour * (1.0 + 0.12 * fbm(x, y, 0.3, 2, seed + 1))[:, None]


def concrete_tiles(along: np.ndarray, across: np.ndarray, seed: int) -> np.ndarray:
    """Sidewalk ``[n, 3]``: 1.5 m concrete slabs with joints."""
    tone = 0.57 + 0.08 * cell_random(along, across, 1.5, 1.5, seed) + 0.05 * (value_noise(along, across, 2.5, seed + 1) - 0.5)
    joint = stripe(along, 1.5, 0.12) | stripe(across, 1.5, 0.12)
    tone = np.where(joint, tone * 0.75, tone)
    return tone[:, None] * _rgb(1.0, 0.98, 0.94)


def gravel_path(x: np.ndarray, y: np.ndarray, seed: int) -> np.ndarray:
    tone = 1.0 + 0.25 * (value_noise(x, y, 3.3, seed) - 0.5) + 0.1 * fbm(x, y, 0.3, 2, seed + 1)
    return tone[:, None] * _rgb(0.64, 0.56, 0.42)


def _road_markings(lateral: np.ndarray, along: np.ndarray, cross_dist: np.ndarray, half: float) -> tuple[np.ndarray, np.ndarray]:
    """(white, yellow) boolean ``[n]`` masks of the paint on a road segment.

    ``lateral``: signed offset from the centre line; ``along``: coordinate along the road;
    ``cross_dist``: distance to the nearest crossing road's centre line.
    """
    a = np.abs(lateral)
    near_crossing = cross_dist < half + 5.0
    yellow = (a > 0.1) & (a < 0.32) & ~near_crossing
    dashes = (np.abs(a - LANE_WIDTH) < 0.13) & stripe(along, DASH_PERIOD, DASH_LENGTH) & ~near_crossing
    edge = (a > half - 0.5) & (a < half - 0.28) & (cross_dist > half)
    zebra = (cross_dist > half + 0.6) & (cross_dist < half + 3.6) & (a < half - 0.6) & stripe(lateral, 1.3, 0.65, offset=0.3)
    stop = (cross_dist > half + 4.0) & (cross_dist < half + 4.4) & (a < half - 0.6)
    return dashes | edge | zebra | stop, yellow


def _nearest_offset(coord: np.ndarray, lines: np.ndarray) -> np.ndarray:
    """Signed offset ``[n]`` from the nearest of the ``lines`` (road centre coordinates)."""
    if len(lines) == 0:
        return np.full(coord.shape, np.inf)
    diff = coord[:, None] - lines[None, :]
    return diff[np.arange(len(coord)), np.abs(diff).argmin(1)]


def ground_albedo(x: np.ndarray, y: np.ndarray, layout: "CityLayout") -> np.ndarray:
    """Albedo ``[n, 3]`` of the ground at ``x, y`` ``[n]``: roads, sidewalks, blocks."""
    seed = layout.seed
    half = layout.road_width / 2
    off_v = _nearest_offset(x, layout.road_x)  # from north-south roads (x = const)
    off_h = _nearest_offset(y, layout.road_y)  # from east-west roads (y = const)
    on_v, on_h = np.abs(off_v) < half, np.abs(off_h) < half
    road = on_v | on_h
    sidewalk_v = ~road & (np.abs(off_v) < half + layout.sidewalk_width)
    sidewalk_h = ~road & ~sidewalk_v & (np.abs(off_h) < half + layout.sidewalk_width)

    colour = np.zeros((len(x), 3))
    # Roads: asphalt + paint (markings belong to the road the point is on; none inside crossings).
    if road.any():
        r = road
        colour[r] = asphalt(x[r], y[r], seed)
        for on, lateral, along, cross in ((on_h & ~on_v, off_h, x, off_v), (on_v & ~on_h, off_v, y, off_h)):
            if on.any():
                white, yellow = _road_markings(lateral[on], along[on], np.abs(cross[on]), half)
                paint = colour[on]
                paint[white] = np.array([0.86, 0.86, 0.84]) * (1.0 + 0.06 * (value_noise(x[on][white], y[on][white], 4.0, seed + 9) - 0.5))[:, None]
                paint[yellow] = np.array([0.85, 0.68, 0.16])
                colour[on] = paint
    for side, lateral, along in ((sidewalk_v, off_v, y), (sidewalk_h, off_h, x)):
        if side.any():
            tiles = concrete_tiles(along[side], np.abs(lateral[side]), seed + 20)
            kerb = np.abs(lateral[side]) < half + 0.3
            tiles[kerb] = 0.74
            colour[side] = tiles

    block = ~road & ~sidewalk_v & ~sidewalk_h
    if block.any():
        colour[block] = _block_albedo(x[block], y[block], layout)
    return colour


def _block_albedo(x: np.ndarray, y: np.ndarray, layout: "CityLayout") -> np.ndarray:
    """Albedo ``[n, 3]`` inside city blocks, by the block's kind."""
    seed = layout.seed
    bi = np.searchsorted(layout.road_x, x)
    bj = np.searchsorted(layout.road_y, y)
    kinds = layout.block_kinds[bi, bj]
    colour = np.zeros((len(x), 3))

    sel = kinds == BLOCK_BUILDINGS
    if sel.any():
        xs, ys = x[sel], y[sel]
        lawn = fbm(xs, ys, 0.06, 2, seed + 30) > 0.08
        c = paving(xs, ys, seed + 31)
        c[lawn] = grass(xs[lawn], ys[lawn], seed + 32)
        colour[sel] = c

    sel = kinds == BLOCK_PARKING
    if sel.any():
        xs, ys = x[sel], y[sel]
        x0 = layout.block_lo_x[bi[sel]] + PARKING_INSET
        y0 = layout.block_lo_y[bj[sel]] + PARKING_INSET
        lx, ly = xs - x0, ys - y0
        c = asphalt(xs, ys, seed + 40, base=0.33)
        period = 2 * STALL_DEPTH + AISLE_WIDTH
        in_row = np.mod(ly, period)
        stall_rows = (in_row < STALL_DEPTH) | (in_row >= STALL_DEPTH + AISLE_WIDTH)
        separators = stall_rows & stripe(lx, STALL_WIDTH, 0.15)
        ends = (np.abs(in_row - STALL_DEPTH) < 0.08) | (np.abs(in_row - (STALL_DEPTH + AISLE_WIDTH)) < 0.08)
        x1 = layout.block_hi_x[bi[sel]] - PARKING_INSET
        y1 = layout.block_hi_y[bj[sel]] - PARKING_INSET
        inside = (lx > 0) & (ly > 0) & (xs < x1) & (ys < y1)
        paint = (separators | ends) & inside
        c[paint] = 0.85
        edge = ~inside  # planted strip around the lot
        c[edge] = grass(xs[edge], ys[edge], seed + 41)
        colour[sel] = c

    sel = kinds == BLOCK_PARK
    if sel.any():
        xs, ys = x[sel], y[sel]
        c = grass(xs, ys, seed + 50)
        bx0, bx1 = layout.block_lo_x[bi[sel]], layout.block_hi_x[bi[sel]]
        by0, by1 = layout.block_lo_y[bj[sel]], layout.block_hi_y[bj[sel]]
        cx, cy = (bx0 + bx1) / 2, (by0 + by1) / 2
        ring = np.abs(np.hypot(xs - cx, ys - cy) - 0.3 * np.minimum(bx1 - bx0, by1 - by0)) < 1.1
        dx, dy = bx1 - bx0, by1 - by0
        diagonal = np.abs((xs - bx0) * dy - (ys - by0) * dx) / np.hypot(dx, dy) < 1.0
        path = ring | diagonal
        c[path] = gravel_path(xs[path], ys[path], seed + 51)
        colour[sel] = c
    return colour


# --- buildings ------------------------------------------------------------------------------

FACADE_PUNCHED, FACADE_CURTAIN, FACADE_BRICK = 0, 1, 2
ROOF_GRAVEL, ROOF_MEMBRANE, ROOF_GREEN = 0, 1, 2


def _window_mask(u: np.ndarray, in_floor: np.ndarray, upper: np.ndarray, building: "Building") -> np.ndarray:
    """Boolean ``[n]``: punched windows of the floors above the ground floor."""
    window = upper & (in_floor > 0.9) & (in_floor < 0.9 + building.window_height)
    return window & (np.mod(u, building.window_pitch) > 0.5 * (building.window_pitch - building.window_width)) & (
        np.mod(u, building.window_pitch) < 0.5 * (building.window_pitch + building.window_width)
    )


def _curtain_mullion(u: np.ndarray, v: np.ndarray, building: "Building") -> np.ndarray:
    """Boolean ``[n]``: the frame between the glass panels of a curtain wall."""
    return stripe(u, building.window_pitch / 2, 0.14) | stripe(v, building.floor_height, 0.25)


def _shop_front(u: np.ndarray, v: np.ndarray, building: "Building") -> np.ndarray:
    """Boolean ``[n]``: the ground floor's dark shop windows between pillars."""
    return (v > 0.3) & (v < building.floor_height - 0.6) & ~stripe(u, 4.0, 0.6)


def _facade_trim(v: np.ndarray, building: "Building") -> np.ndarray:
    """Boolean ``[n]``: the canopy band above the shops and the parapet (never glass)."""
    floor_h = building.floor_height
    return ((v >= floor_h - 0.6) & (v < floor_h - 0.2)) | (v > building.height - 0.7)


def facade_glass_mask(u: np.ndarray, v: np.ndarray, building: "Building") -> np.ndarray:
    """Boolean ``[n]``: the wall at (``u``, ``v``) is glass (windows, curtain panels, shop fronts),
    the pixels :func:`facade_albedo` colours as glass; a renderer can make them reflective."""
    if building.facade == FACADE_CURTAIN:
        glass = ~_curtain_mullion(u, v, building)
    else:
        glass = _window_mask(u, np.mod(v, building.floor_height), v >= building.floor_height, building)
    return (glass | _shop_front(u, v, building)) & ~_facade_trim(v, building)


def facade_albedo(u: np.ndarray, v: np.ndarray, building: "Building", wall: int) -> np.ndarray:
    """Albedo ``[n, 3]`` of a wall at (``u`` along the wall, ``v`` height above ground), metres."""
    seed = building.seed * 7 + wall
    n = len(u)
    base = np.broadcast_to(building.wall_colour, (n, 3)).copy()
    floor_h = building.floor_height
    if building.facade == FACADE_BRICK:
        base *= (0.85 + 0.3 * cell_random(u + 0.5 * np.mod(np.floor(v / 0.5), 2), v, 1.0, 0.5, seed))[:, None]
    base *= (1.0 + 0.1 * fbm(u * 3.0, v * 0.15, 0.3, 2, seed + 1))[:, None]  # vertical weathering streaks

    in_floor = np.mod(v, floor_h)
    floor_index = np.floor(v / floor_h)
    upper = v >= floor_h
    if building.facade == FACADE_CURTAIN:
        panel_w = building.window_pitch / 2
        glass_tone = 0.7 + 0.6 * cell_random(u, v, panel_w, floor_h, seed + 2)
        sky = 0.12 * fbm(u, v, 0.05, 2, seed + 3)
        glass = building.glass_colour[None, :] * glass_tone[:, None] + sky[:, None]
        colour = np.where(_curtain_mullion(u, v, building)[:, None], base * 0.9, glass)
    else:
        window = _window_mask(u, in_floor, upper, building)
        pane = cell_random(u, floor_index, building.window_pitch, 1.0, seed + 4)  # blinds / lights / reflections
        glass = building.glass_colour[None, :] * (0.6 + 0.9 * pane)[:, None]
        colour = np.where(window[:, None], glass, base)
        sill = upper & (np.abs(in_floor - 0.82) < 0.1)
        colour[sill] *= 1.15
    # Ground floor: shop fronts (dark glass between pillars) and a canopy band.
    shop = _shop_front(u, v, building)
    colour[shop] = np.array([0.12, 0.14, 0.16]) + 0.1 * cell_random(u[shop], v[shop], 4.0, 10.0, seed + 5)[:, None]
    band = (v >= floor_h - 0.6) & (v < floor_h - 0.2)
    colour[band] = building.accent_colour
    top = v > building.height - 0.7
    colour[top] = base[top] * 1.15  # parapet
    return colour


def roof_albedo(x: np.ndarray, y: np.ndarray, building: "Building") -> np.ndarray:
    """Albedo ``[n, 3]`` of a flat roof at ``x, y``: membrane/gravel/green, parapet, solar panels."""
    seed = building.seed * 11 + 3
    if building.roof == ROOF_GREEN:
        colour = grass(x, y, seed) * 0.9
    elif building.roof == ROOF_MEMBRANE:
        # Membrane sheets 2 m wide of slightly different tone, welded seams, dirt.
        tone = 0.64 + 0.08 * cell_random(x, y, 2.0, 9.0, seed) + 0.05 * fbm(x, y, 0.2, 2, seed) + 0.05 * (value_noise(x, y, 3.0, seed + 1) - 0.5)
        tone = np.where(stripe(x, 2.0, 0.2), tone * 0.8, tone)
        colour = tone[:, None] * _rgb(0.98, 0.98, 1.0)
    else:
        # Gravel ballast with a grid of concrete walkway pavers.
        tone = 0.44 + 0.14 * (value_noise(x, y, 3.3, seed) - 0.5) + 0.08 * fbm(x, y, 0.25, 2, seed + 1)
        colour = tone[:, None] * _rgb(1.0, 0.97, 0.92)
        walkway = stripe(x - building.x0, 9.0, 1.2, offset=3.0) | stripe(y - building.y0, 9.0, 1.2, offset=3.0)
        paver = 0.62 + 0.1 * cell_random(x, y, 0.6, 0.6, seed + 5)
        paver = np.where(stripe(x, 0.6, 0.08) | stripe(y, 0.6, 0.08), paver * 0.8, paver)
        colour[walkway] = paver[walkway, None] * _rgb(1.0, 0.99, 0.96)
    drains = (np.hypot(np.mod(x - building.x0, 7.0) - 3.5, np.mod(y - building.y0, 7.0) - 3.5) < 0.35)
    colour[drains] *= 0.45
    stains = np.clip((fbm(x, y, 0.1, 2, seed + 2) - 0.12) * 2.0, 0.0, 0.3)
    colour = colour * (1.0 - stains)[:, None]

    if building.solar is not None:
        sx0, sy0, sx1, sy1 = building.solar
        inside = (x > sx0) & (x < sx1) & (y > sy0) & (y < sy1)
        lx, ly = x - sx0, y - sy0
        gap = stripe(lx, 1.2, 0.18) | stripe(ly, 1.9, 0.25)
        panel = inside & ~gap
        cells = cell_random(lx[panel], ly[panel], 1.2, 1.9, seed + 4)
        colour[panel] = np.array([0.10, 0.13, 0.28]) * (0.8 + 0.5 * cells)[:, None] + 0.04 * stripe(lx[panel], 0.3, 0.03)[:, None]
        colour[inside & gap] = 0.6

    edge = np.minimum.reduce([x - building.x0, building.x1 - x, y - building.y0, building.y1 - y])
    colour[edge < 0.45] = building.wall_colour * 1.2
    return colour
