"""Benchmark: cost of one coverage marking on the reference satellite (rays per second).

    python bench/coverage_cost.py [--repeats 2000] [--out bench/results/coverage_cost.json]

One marking = cast the camera's ray grid from a pose (Embree through trimesh), keep hits inside
the depth band, bump the per-triangle counters. Timed with ``time.perf_counter_ns`` around each
call after a warm-up; the median is robust to the noise of a shared machine. Reported:

* ``mark``: the whole ``CoverageMap.mark`` from a typical pose -- the default camera (64 x 48 rays,
  60 x 45 deg) 0.7 m from the surface, looking at the bus and a panel root;
* ``cast``: the ray cast alone (``PinholeCamera.cast``) from the same pose, and Embree's own call
  (``intersects_first``) inside it;
* ``mission_pose``: ``mark`` from a desired camera pose of the reference helix around the satellite
  (about 2 m from the bus: the clearance is measured from the panel tips), and the share of it
  the centroid sightings take (``mark`` against the grid's rays alone, :func:`grid_mark`);
* ``batched``: the Embree scene on the rays of ``k`` consecutive mission markings in one call
  against ``k`` calls of one marking each, per marking (k = 1, 2, 5, 10), interleaved: what
  batching several camera poses per Embree call would save (Embree's cost is per ray);
* ``numpy_fallback``: ``mark`` with the NumPy Moller-Trumbore caster (what runs without embreex);
* ``vs_trimesh_path``: ``mark`` as it was before it called the embreex scene directly (rays through
  trimesh's ``intersects_first``, the broadcast normalisation, the boolean-indexed counter
  update, both coverage sums redone after every marking; :class:`LegacyCoverage` below) against
  today's, timed interleaved in one process (one sample of each in turn) so that the shared
  machine's load falls on both alike: from both poses, and over a ``sequence`` of consecutive
  mission markings (desired camera poses 0.03 m apart along the helix, each marking followed by
  the coverage reads the mission loop does); the results of the two are checked bit for bit first.
  Both count the grid's rays only (the centroid sightings came later and are timed on their own).
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np
import trimesh

from breve.inspection import CoverageMap, PinholeCamera, SatelliteTarget
from breve.inspection.raycast import T_MIN, NumpyRayCaster
from _common import environment, median_ns, write_result  # bench/ is on sys.path when run as a script

SPEC = Path(__file__).resolve().parents[1] / "specs" / "inspection.yaml"


def look_at(eye: np.ndarray, at: np.ndarray) -> np.ndarray:
    """World-from-camera rotation with +z from ``eye`` to ``at`` and +x horizontal."""
    z = (at - eye) / np.linalg.norm(at - eye)
    x = np.cross([0.0, 0.0, 1.0], z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def typical_pose(target, standoff: float = 0.7):
    """Camera ``standoff`` metres off the surface point seen from direction (1, 0.6, 0.4)."""
    u = np.array([1.0, 0.6, 0.4])
    u /= np.linalg.norm(u)
    _, t = target.ray_caster.first_hit(3.0 * u, -u)
    aim = 3.0 * u - t[0] * u
    eye = aim + standoff * u
    return look_at(eye, aim), eye


def mission_pose(target, s_fraction: float = 0.37):
    """The desired camera pose of the reference mission's helix at a fraction of its length."""
    from breve.guidance import MissionGuidance
    from breve.spec import load_spec

    guidance = MissionGuidance(target, load_spec(SPEC).guidance)
    ref = guidance.reference_at(0.0, s_fraction * guidance.length, 0.0, 0.0)
    return ref.R_W_ed, ref.p_ed_W


def legacy_first_hit(caster, origins, directions):
    """``EmbreeRayCaster.first_hit`` as it was before it called the embreex scene itself."""
    d = np.asarray(directions, dtype=float).reshape(-1, 3)
    n = np.sqrt(np.einsum("ij,ij->i", d, d))
    if not np.all(n > 0):
        raise ValueError("ray directions must be non-zero")
    d = d / n[:, None]
    o = np.asarray(origins, dtype=float)
    o_rays = np.broadcast_to(o, (len(d), 3)) if o.shape == (3,) else o
    tri = np.asarray(caster._intersector.intersects_first(o_rays, d), dtype=np.int64)
    hit = tri >= 0
    with np.errstate(divide="ignore", invalid="ignore"):   # the float64 plane distance as it was
        n = np.take(caster._tables.normal, np.where(hit, tri, 0), axis=0)
        n_o = n @ o if o.ndim == 1 else np.einsum("ij,ij->i", n, o)
        t = (np.take(caster._tables.offset, np.where(hit, tri, 0)) - n_o) / np.einsum("ij,ij->i", n, d)
    ok = hit & (t > T_MIN)
    return np.where(ok, tri, -1), np.where(ok, t, np.inf)


class LegacyCoverage:
    """``CoverageMap`` as it was: the legacy cast, the boolean-indexed counter update, both sums of
    eq. (1) redone after every marking (read as the mission loop reads them, after each mark)."""

    def __init__(self, target):
        self.caster = target.ray_caster
        self.areas = np.asarray(target.triangle_areas, dtype=float)
        self.total = float(target.total_area)
        self.counts = np.zeros(len(self.areas), dtype=np.int64)

    def mark(self, camera, R_W_cam, p_W) -> int:
        origin, d = camera.rays_W(R_W_cam, p_W)
        tri, t = legacy_first_hit(self.caster, origin, d)
        tri = np.where((t >= camera.near) & (t <= camera.far), tri, -1)
        seen = np.zeros(len(self.counts), dtype=bool)
        seen[tri[tri >= 0]] = True
        new = int(np.count_nonzero(seen & (self.counts == 0)))
        self.counts[seen] += 1
        return new

    def fractions(self) -> tuple[float, float]:
        return (float(self.areas[self.counts >= 1].sum() / self.total),
                float(self.areas[self.counts >= 2].sum() / self.total))


def mission_sequence(target, camera_spec=None, n: int = 300, s_fraction: float = 0.3):
    """``n`` consecutive desired camera poses of the reference helix, one per marking: spaced
    ``mark_every * controller.dt * cruise_speed`` along the path (0.03 m)."""
    from breve.guidance import MissionGuidance
    from breve.spec import load_spec

    spec = load_spec(SPEC)
    guidance = MissionGuidance(target, spec.guidance)
    ds = spec.inspection.mark_every * spec.controller.dt * spec.guidance.orbit.cruise_speed  # [m]
    s0 = s_fraction * guidance.length
    refs = [guidance.reference_at(0.0, s0 + k * ds, 0.0, 0.0) for k in range(n)]
    return [(ref.R_W_ed, ref.p_ed_W) for ref in refs]


def interleaved_median_ns(fns: dict, repeats: int, warmup: int = 200) -> dict:
    """Median wall time [ns] of each of ``fns`` (name -> callable), calling them in turn."""
    for _ in range(min(warmup, repeats)):
        for fn in fns.values():
            fn()
    samples = {name: [] for name in fns}
    for _ in range(repeats):
        for name, fn in fns.items():
            t0 = time.perf_counter_ns()
            fn()
            samples[name].append(time.perf_counter_ns() - t0)
    return {name: float(statistics.median(s)) for name, s in samples.items()}


def grid_mark(cover: CoverageMap, camera, R, p) -> int:
    """A marking of the grid's rays alone (``mark`` without the centroid sightings)."""
    return cover.mark_triangles(camera.cast(cover.target, R, p)[0])


def check_same_as_legacy(target, camera, poses) -> None:
    """Today's cast and marking give the legacy path's triangles, distances, counters and
    coverage, bit for bit, over ``poses`` marked in turn."""
    caster = target.ray_caster
    cover, legacy = CoverageMap(target), LegacyCoverage(target)
    for R, p in poses:
        origin, d = camera.rays_W(R, p)
        (tri, t), (tri_l, t_l) = caster.first_hit(origin, d), legacy_first_hit(caster, origin, d)
        assert np.array_equal(tri, tri_l) and np.array_equal(t.view(np.int64), t_l.view(np.int64))
        assert grid_mark(cover, camera, R, p) == legacy.mark(camera, R, p)
        assert np.array_equal(cover.counts, legacy.counts)
        assert (cover.coverage, cover.coverage_twice) == legacy.fractions()


def sequence_median_ns(cover: CoverageMap, legacy: LegacyCoverage, camera, poses, rounds: int) -> dict:
    """Per-marking median [ns] of mark + coverage reads over the pose sequence, legacy and today
    one after the other at each pose; the maps start empty at each round, as a mission does."""
    samples = {"legacy": [], "today": []}
    for _ in range(rounds):
        cover.reset()
        legacy.counts[:] = 0
        for R, p in poses:
            t0 = time.perf_counter_ns()
            legacy.mark(camera, R, p)
            legacy.fractions()
            t1 = time.perf_counter_ns()
            grid_mark(cover, camera, R, p)
            cover.coverage, cover.coverage_twice
            t2 = time.perf_counter_ns()
            samples["legacy"].append(t1 - t0)
            samples["today"].append(t2 - t1)
    return {name: float(statistics.median(s)) for name, s in samples.items()}


def scene_rays(caster, camera, poses) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per pose, the float32 (origins, directions) the embreex scene takes (contiguous)."""
    rays = []
    for R, p in poses:
        origin, d = camera.rays_W(R, p)
        o = np.broadcast_to(origin, d.shape)
        o_s = ((o.astype(np.float32).astype(np.float64) - caster._scene_origin) * caster._scene_scale).astype(np.float32)
        rays.append((np.ascontiguousarray(o_s), trimesh.util.unitize(d.astype(np.float32)).astype(np.float32)))
    return rays


def batched_median_ns(caster, camera, poses, sizes=(1, 2, 5, 10), repeats: int = 200) -> dict:
    """Per marking [ns]: ``k`` scene calls of one pose's rays each vs one call on all ``k``
    poses' rays (the same rays), interleaved, over ``poses`` taken ``k`` at a time."""
    scene, out = caster._scene, {}
    for k in sizes:
        per_marking = {"separate": [], "batched": []}
        groups = [scene_rays(caster, camera, poses[i:i + k]) for i in range(0, len(poses) - k + 1, k)]
        for g in groups:
            o, d = np.concatenate([o for o, _ in g]), np.concatenate([d for _, d in g])
            # the same triangles either way
            assert np.array_equal(scene.run(o, d), np.concatenate([scene.run(oi, di) for oi, di in g]))
            fns = {"separate": lambda g=g: [scene.run(oi, di) for oi, di in g],
                   "batched": lambda o=o, d=d: scene.run(o, d)}
            medians = interleaved_median_ns(fns, max(3, repeats // len(groups)), warmup=2)
            for name, ns in medians.items():
                per_marking[name].append(ns / k)
        out[k] = {name: float(statistics.median(v)) for name, v in per_marking.items()}
    return out


def run(repeats: int = 2000, fallback_repeats: int = 20) -> dict:
    target = SatelliteTarget()
    cam = PinholeCamera()
    R, p = typical_pose(target)
    cover = CoverageMap(target)
    n = cam.n_rays

    t_mark = median_ns(lambda: cover.mark(cam, R, p), repeats)
    counted = cover.last_rays_counted
    t_cast = median_ns(lambda: cam.cast(target, R, p), repeats)
    origin, d = cam.rays_W(R, p)
    o = np.broadcast_to(origin, d.shape)
    t_embree = median_ns(lambda: target.ray_caster._intersector.intersects_first(o, d), repeats)  # trimesh's call
    scene = target.ray_caster._scene
    o_s = ((o.astype(np.float32).astype(np.float64) - target.ray_caster._scene_origin)
           * target.ray_caster._scene_scale).astype(np.float32)
    d_s = trimesh.util.unitize(d.astype(np.float32)).astype(np.float32)
    t_scene = median_ns(lambda: scene.run(o_s, d_s), repeats)  # the embreex scene on ready float32 rays

    R_m, p_m = mission_pose(target)
    t_mission = median_ns(lambda: cover.mark(cam, R_m, p_m), repeats)
    counted_mission = cover.last_rays_counted
    t_grid_mission = median_ns(lambda: grid_mark(cover, cam, R_m, p_m), repeats)
    counted_grid = cover.last_rays_counted

    sequence = mission_sequence(target)
    check_same_as_legacy(target, cam, [(R, p), (R_m, p_m)] + sequence)
    legacy = LegacyCoverage(target)
    vs = interleaved_median_ns({
        "typical_legacy": lambda: legacy.mark(cam, R, p),
        "typical": lambda: grid_mark(cover, cam, R, p),
        "mission_legacy": lambda: legacy.mark(cam, R_m, p_m),
        "mission": lambda: grid_mark(cover, cam, R_m, p_m),
    }, repeats)
    rounds = max(1, repeats // len(sequence))
    seq = sequence_median_ns(cover, legacy, cam, sequence, rounds)
    vs["sequence_legacy"], vs["sequence"] = seq["legacy"], seq["today"]

    batched = batched_median_ns(target.ray_caster, cam, sequence[:100], repeats=repeats // 4)

    slow = SatelliteTarget(backend="numpy")
    assert isinstance(slow.ray_caster, NumpyRayCaster)
    slow_cover = CoverageMap(slow)
    t_numpy = median_ns(lambda: slow_cover.mark(cam, R, p), fallback_repeats, warmup=2)

    def rate(ns: float) -> float:
        return round(n / (ns * 1e-9))

    return {
        "target": "reference_satellite",
        "n_triangles": target.n_triangles,
        "camera": {"h_fov_deg": cam.h_fov_deg, "v_fov_deg": cam.v_fov_deg, "n_rays_h": cam.n_rays_h,
                   "n_rays_v": cam.n_rays_v, "near": cam.near, "far": cam.far},
        "repeats": repeats,
        "typical_pose": {"standoff_m": 0.7, "rays_counted": counted,
                         "mark_us": round(t_mark / 1e3, 1), "mark_rays_per_s": rate(t_mark),
                         "cast_us": round(t_cast / 1e3, 1), "cast_rays_per_s": rate(t_cast),
                         "embree_call_us": round(t_embree / 1e3, 1), "embree_rays_per_s": rate(t_embree),
                         "embree_scene_us": round(t_scene / 1e3, 1), "embree_scene_rays_per_s": rate(t_scene)},
        "mission_pose": {"camera_to_origin_m": round(float(np.linalg.norm(p_m)), 3), "rays_counted": counted_mission,
                         "mark_us": round(t_mission / 1e3, 1), "mark_rays_per_s": rate(t_mission),
                         "grid_only_us": round(t_grid_mission / 1e3, 1), "grid_rays_counted": counted_grid,
                         "sightings_share": round(1.0 - t_grid_mission / t_mission, 3)},
        "vs_trimesh_path": {pose: {"legacy_mark_us": round(vs[f"{pose}_legacy"] / 1e3, 1),
                                   "mark_us": round(vs[pose] / 1e3, 1),
                                   "speedup": round(vs[f"{pose}_legacy"] / vs[pose], 2)}
                            for pose in ("typical", "mission", "sequence")},
        "sequence": {"markings": len(sequence), "rounds": rounds,
                     "spacing_m": round(float(np.linalg.norm(sequence[1][1] - sequence[0][1])), 4)},
        "batched": {str(k): {"separate_us_per_marking": round(v["separate"] / 1e3, 1),
                             "batched_us_per_marking": round(v["batched"] / 1e3, 1),
                             "saving": round(1.0 - v["batched"] / v["separate"], 3)} for k, v in batched.items()},
        "numpy_fallback": {"repeats": fallback_repeats, "mark_us": round(t_numpy / 1e3, 1),
                           "mark_rays_per_s": rate(t_numpy), "slowdown_vs_embree": round(t_numpy / t_mark, 1)},
        **environment(trimesh=trimesh.__version__),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=2000)
    parser.add_argument("--fallback-repeats", type=int, default=20)
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "coverage_cost.json")
    args = parser.parse_args()
    r = run(args.repeats, args.fallback_repeats)
    c, tp, mp, nf = r["camera"], r["typical_pose"], r["mission_pose"], r["numpy_fallback"]
    print(f"reference satellite ({r['n_triangles']} triangles), camera {c['n_rays_h']}x{c['n_rays_v']} rays "
          f"{c['h_fov_deg']}x{c['v_fov_deg']} deg, band [{c['near']}, {c['far']}] m; median of {r['repeats']}")
    print(f"  mark at 0.7 m        {tp['mark_us']:8.1f} us  {tp['mark_rays_per_s'] / 1e6:6.2f} M rays/s "
          f"({tp['rays_counted']} rays counted)")
    print(f"  cast alone           {tp['cast_us']:8.1f} us  {tp['cast_rays_per_s'] / 1e6:6.2f} M rays/s")
    print(f"  intersects_first     {tp['embree_call_us']:8.1f} us  {tp['embree_rays_per_s'] / 1e6:6.2f} M rays/s "
          "(trimesh's call)")
    print(f"  Embree scene alone   {tp['embree_scene_us']:8.1f} us  {tp['embree_scene_rays_per_s'] / 1e6:6.2f} M rays/s "
          "(float32 rays ready: the floor)")
    print(f"  mark, mission pose   {mp['mark_us']:8.1f} us  {mp['mark_rays_per_s'] / 1e6:6.2f} M rays/s "
          f"({mp['rays_counted']} rays counted)")
    print(f"  grid's rays alone    {mp['grid_only_us']:8.1f} us  ({mp['grid_rays_counted']} rays counted; the centroid "
          f"sightings take {100 * mp['sightings_share']:.0f} % of the marking)")
    sq = r["sequence"]
    print("  before -> today, the grid's rays (interleaved in this process; same triangles, distances, coverage "
          "bit for bit):")
    labels = {"typical": "mark at 0.7 m", "mission": "mark, mission pose",
              "sequence": f"mission marking + coverage reads ({sq['markings']} poses {sq['spacing_m']} m apart, "
                          f"x{sq['rounds']})"}
    for pose, v in r["vs_trimesh_path"].items():
        print(f"    {v['legacy_mark_us']:8.1f} us -> {v['mark_us']:8.1f} us  {v['speedup']:.2f}x  {labels[pose]}")
    print("  Embree scene, k consecutive mission markings' rays in one call vs k calls (per marking):")
    for k, v in r["batched"].items():
        print(f"    k = {k:>2}: {v['separate_us_per_marking']:8.1f} us -> {v['batched_us_per_marking']:8.1f} us "
              f"({100 * v['saving']:+.1f} % saved)")
    print(f"  NumPy fallback mark  {nf['mark_us']:8.1f} us  {nf['mark_rays_per_s'] / 1e6:6.2f} M rays/s "
          f"({nf['slowdown_vs_embree']}x slower)")
    write_result(r, args.out)


if __name__ == "__main__":
    main()
