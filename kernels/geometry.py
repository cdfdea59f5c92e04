"""Device functions shared by the stages: hashing, segment and polygon tests.

These mirror, operation for operation, the float32 code of ``garl_warp.env.reference``.
"""

import warp as wp

wp.set_module_options({"enable_backward": False})

_M1 = wp.constant(wp.uint32(0x7FEB352D))
_M2 = wp.constant(wp.uint32(0x846CA68B))
_GOLDEN = wp.constant(wp.uint32(0x9E3779B9))
_EPISODE_MUL = wp.constant(wp.uint32(0x85EBCA6B))
_INDEX_MUL = wp.constant(wp.uint32(0xC2B2AE35))
_INDEX_ADD = wp.constant(wp.uint32(0x27D4EB2F))
_INV_2_24 = wp.constant(1.0 / 16777216.0)


@wp.func
def mix32(x: wp.uint32) -> wp.uint32:
    x = x ^ (x >> wp.uint32(16))
    x = x * _M1
    x = x ^ (x >> wp.uint32(15))
    x = x * _M2
    x = x ^ (x >> wp.uint32(16))
    return x


@wp.func
def uniform01(seed: wp.uint32, world: int, episode: int, index: int) -> float:
    """Counter-based uniform draw in [0, 1): the same numbers as ``reference.uniform01``."""
    h = mix32(seed ^ _GOLDEN)
    h = mix32(h ^ wp.uint32(world))
    h = mix32(h ^ (wp.uint32(episode) * _EPISODE_MUL))
    h = mix32(h ^ (wp.uint32(index) * _INDEX_MUL + _INDEX_ADD))
    return float(h >> wp.uint32(8)) * _INV_2_24


@wp.func
def segments_touch(p: wp.vec2, q: wp.vec2, a: wp.vec2, b: wp.vec2) -> bool:
    """Whether segment p->q touches or crosses segment a->b (orientation test; the bounding
    boxes must overlap too, so that collinear segments apart, or a hover on an edge's line
    beyond its end, do not count)."""
    if wp.min(p[0], q[0]) > wp.max(a[0], b[0]) or wp.min(a[0], b[0]) > wp.max(p[0], q[0]):
        return False
    if wp.min(p[1], q[1]) > wp.max(a[1], b[1]) or wp.min(a[1], b[1]) > wp.max(p[1], q[1]):
        return False
    d1 = (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])
    d2 = (b[0] - a[0]) * (q[1] - a[1]) - (b[1] - a[1]) * (q[0] - a[0])
    d3 = (q[0] - p[0]) * (a[1] - p[1]) - (q[1] - p[1]) * (a[0] - p[0])
    d4 = (q[0] - p[0]) * (b[1] - p[1]) - (q[1] - p[1]) * (b[0] - p[0])
    return d1 * d2 <= 0.0 and d3 * d4 <= 0.0


@wp.func
def inside_polygon(
    q: wp.vec2, start: int, end: int, edge_a: wp.array(dtype=wp.vec2),
    edge_b: wp.array(dtype=wp.vec2),
) -> bool:
    """Even-odd test of q against the polygon made of edges start:end."""
    crossings = int(0)
    for e in range(start, end):
        a = edge_a[e]
        b = edge_b[e]
        if (a[1] > q[1]) != (b[1] > q[1]):
            xc = a[0] + (q[1] - a[1]) * (b[0] - a[0]) / (b[1] - a[1])
            if q[0] < xc:
                crossings += 1
    return crossings % 2 == 1
