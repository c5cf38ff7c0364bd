"""Accuracy of the LiDAR processing on real KITTI data and on labelled simulated scans.

Part 1, real (KITTI tracking sequence 0000, frame 0): the Velodyne scan is brought into the
ego (IMU) frame with ``calib/0000.txt`` and processed; the frame-0 labels of
``label_02/0000.txt`` are converted to ego-frame boxes with :mod:`fusionmot.datasets.kitti`.
For the labelled cars (``Car``, and ``Van`` listed apart) and pedestrians within 40 m it
reports how many get a cluster position within 1 m of the box centre, the position error of
the nearest cluster for each position method (point centroid, cell-centroid mean, L-shape
box centre), and how many clusters inside the labelled region (camera field of view, within
40 m) fall on no labelled object (KITTI labels only road users in the camera's view: poles,
walls, trees and parked bicycles are real objects but count here as "no object").

Part 2, simulated (``fusionmot.sim``: ray-cast HDL-64E and the paper's two Robosense M1, with
per-point labels 0 = ground, k = object id) on the ``urban`` and ``slope`` scenarios:
ground precision / recall / F1 for this package's ground method and for Patchwork++;
cluster purity (fraction of a cluster's points from its majority label) and completeness
(fraction of an object's non-ground ROI points in its main cluster); under-/over-clustering
counts; and the centroid error against the true box centre of the road users.

Run::

    .venv/bin/python benchmarks/lidar_accuracy.py              # ~1 min
    .venv/bin/python benchmarks/lidar_accuracy.py --frames 5   # sim frames per scenario
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from fusionmot.lidar import LidarConfig, LidarProcessor
from fusionmot.lidar.ground import PatchworkGround

REPO = Path(__file__).resolve().parents[1]
DEFAULT_DATA = REPO.parent / "shared" / "data"
POSITIONS = ("centroid", "voxel_centroid", "box")


def inside_box(xy: np.ndarray, box, margin: float = 0.0) -> np.ndarray:
    """Boolean (N,) for points whose (x, y) lie in the box footprint grown by ``margin``."""
    c, s = np.cos(box.psi), np.sin(box.psi)
    d = xy - [box.x, box.y]
    u = d[:, 0] * c + d[:, 1] * s
    v = -d[:, 0] * s + d[:, 1] * c
    return (np.abs(u) <= box.l / 2 + margin) & (np.abs(v) <= box.w / 2 + margin)


# ------------------------------------------------------------------------------ KITTI
def kitti_frame0(data: Path, overrides: dict) -> dict:
    from fusionmot.datasets.kitti import read_calib, read_tracking_labels, read_velodyne

    root = data / "kitti" / "tracking" / "training"
    calib = read_calib(root / "calib" / "0000.txt")
    pts = read_velodyne(root / "velodyne" / "0000" / "000000.bin", calib)  # ego frame
    objs = [o for o in read_tracking_labels(root / "label_02" / "0000.txt") if o.frame == 0]
    boxes = [(o.type, o.to_ego(calib)) for o in objs if not o.is_dontcare]
    dontcare = [o for o in objs if o.is_dontcare]

    out: dict = {"n_points": len(pts), "labels": {}, "positions": {}}
    for t in ("Car", "Van", "Pedestrian", "Cyclist"):
        out["labels"][t] = sum(1 for k, b in boxes if k == t and np.hypot(b.x, b.y) <= 40.0)

    P = calib.P2
    T = calib.T_cam_ego

    def in_fov(x: float, y: float, z: float) -> bool:
        pc = T[:3, :3] @ np.array([x, y, z]) + T[:3, 3]
        if pc[2] <= 0.5:
            return False
        uvw = P @ np.append(pc, 1.0)
        u = uvw[0] / uvw[2]
        return 0.0 <= u < 1242.0

    for position in POSITIONS:
        proc = LidarProcessor(LidarConfig(**{**overrides, "position": position}))
        clusters = proc.process(pts)
        pos = np.array([[c.x, c.y] for c in clusters])
        res: dict = {"n_clusters": len(clusters)}
        for t in ("Car", "Van", "Pedestrian", "Cyclist"):
            errs = []
            for k, b in boxes:
                if k != t or np.hypot(b.x, b.y) > 40.0:
                    continue
                d = np.hypot(pos[:, 0] - b.x, pos[:, 1] - b.y)
                errs.append(float(d.min()))
            errs_a = np.array(errs)
            res[t] = {
                "n": len(errs),
                "hit_1m": int(np.sum(errs_a <= 1.0)),
                "errors": [round(e, 3) for e in errs],
                "median_err_hits": float(np.median(errs_a[errs_a <= 1.0]))
                if np.any(errs_a <= 1.0)
                else None,
            }
        # clusters in the labelled region (camera FOV, <= 40 m) on no labelled object
        region = [
            c
            for c in clusters
            if np.hypot(c.x, c.y) <= 40.0 and in_fov(c.x, c.y, 0.5 * (c.z_min + c.z_max))
        ]
        on_none = 0
        for c in region:
            xy = c.points[:, :2]
            hit = any(inside_box(xy, b, 0.3).mean() >= 0.5 for _, b in boxes)
            if not hit:
                on_none += 1
        res["region_clusters"] = len(region)
        res["region_on_no_object"] = on_none
        res["dontcare_regions"] = len(dontcare)
        out["positions"][position] = res
    return out


# ------------------------------------------------------------------------------ sim
def ground_scores(mask: np.ndarray, labels: np.ndarray) -> tuple[float, float, float]:
    truth = labels == 0
    tp = np.count_nonzero(mask & truth)
    prec = tp / max(np.count_nonzero(mask), 1)
    rec = tp / max(np.count_nonzero(truth), 1)
    f1 = 2 * prec * rec / max(prec + rec, 1e-12)
    return prec, rec, f1


def cluster_scores(clusters, labels: np.ndarray, cand_labels: np.ndarray, world) -> dict:
    """Purity/completeness/under-over clustering/centroid error for one scan."""
    purity_w, purity_n = 0.0, 0
    obj_main: dict[int, tuple[int, int]] = {}  # id -> (cluster index, points of id in it)
    under = 0
    for ci, c in enumerate(clusters):
        lab = labels[c.indices]
        ids, counts = np.unique(lab, return_counts=True)
        purity_w += counts.max()
        purity_n += len(lab)
        big = [i for i, n in zip(ids, counts, strict=True) if i > 0 and n >= 0.1 * len(lab)]
        if len(big) >= 2:
            under += 1
        for i, n in zip(ids, counts, strict=True):
            if i > 0 and n > obj_main.get(int(i), (-1, 0))[1]:
                obj_main[int(i)] = (ci, int(n))
    ids, totals = np.unique(cand_labels[cand_labels > 0], return_counts=True)
    road = {o.id: o for o in world.objects if o.kind in ("car", "pedestrian", "cyclist")}
    comp, comp_road, over, found = [], [], 0, 0
    errs: dict[str, list[float]] = {p: [] for p in ("centroid", "box")}
    n_road = 0
    for i, tot in zip(ids.tolist(), totals.tolist(), strict=True):
        if tot < 10:
            continue
        main = obj_main.get(i)
        comp.append(0.0 if main is None else main[1] / tot)
        if main is not None and main[1] < 0.9 * tot:
            over += 1
        if i in road:
            comp_road.append(comp[-1])
            n_road += 1
            if main is not None:
                found += 1
                c = clusters[main[0]]
                b = road[i].box
                errs["centroid"].append(np.hypot(c.centroid[0] - b.x, c.centroid[1] - b.y))
                errs["box"].append(np.hypot(c.box.x - b.x, c.box.y - b.y))
    return {
        "purity": purity_w / max(purity_n, 1),
        "completeness": float(np.mean(comp)) if comp else float("nan"),
        "completeness_road": float(np.mean(comp_road)) if comp_road else float("nan"),
        "n_objects": len(comp),
        "under": under,
        "over": over,
        "road_users": n_road,
        "road_found": found,
        "err": errs,
    }


def sim_eval(frames: int, sensors: list[str], overrides: dict) -> dict:
    from fusionmot.sim.lidar import LidarSimulator
    from fusionmot.sim.scenario import Scenario

    out: dict = {}
    cfg = LidarConfig(**overrides)
    proc = LidarProcessor(cfg)
    pw = PatchworkGround(LidarConfig(patchwork_sensor_height=None))
    for scen_name in ("urban", "slope"):
        scen = Scenario.load(scen_name, seed=0)
        ks = np.linspace(0, len(scen) - 1, frames).round().astype(int)
        for sensor in sensors:
            sim = LidarSimulator(sensor)
            g_ours, g_pw, cl = [], [], []
            for k in ks:
                frame = scen.frame(int(k))
                scan = sim.scan(frame.world, rng=int(k))
                labels = scan.labels.astype(np.int64)
                mask = proc.ground_mask(scan.points)
                g_ours.append(ground_scores(mask, labels))
                g_pw.append(ground_scores(pw(scan.points[:, :3].astype(np.float64)).mask, labels))
                clusters = proc.process(scan.points)
                # candidate points = what clustering saw (non-ground, ROI): labels of those
                xyz = scan.points[:, :3].astype(np.float64)
                g = proc.ground(xyz)
                r = np.hypot(xyz[:, 0], xyz[:, 1])
                cand = (
                    ~g.mask
                    & (g.height < cfg.max_height_above_ground)
                    & (r >= cfg.min_range)
                    & (r <= cfg.max_range)
                )
                cl.append(cluster_scores(clusters, labels, labels[cand], frame.world))
            key = f"{scen_name}/{sensor}"
            e_c = np.concatenate([c["err"]["centroid"] for c in cl])
            e_b = np.concatenate([c["err"]["box"] for c in cl])
            out[key] = {
                "frames": len(ks),
                "ground_ours_prf": np.mean(g_ours, axis=0).round(4).tolist(),
                "ground_patchwork_prf": np.mean(g_pw, axis=0).round(4).tolist(),
                "purity": round(float(np.mean([c["purity"] for c in cl])), 4),
                "completeness": round(float(np.nanmean([c["completeness"] for c in cl])), 4),
                "completeness_road": round(
                    float(np.nanmean([c["completeness_road"] for c in cl])), 4
                ),
                "objects": int(sum(c["n_objects"] for c in cl)),
                "under": int(sum(c["under"] for c in cl)),
                "over": int(sum(c["over"] for c in cl)),
                "road_users": int(sum(c["road_users"] for c in cl)),
                "road_found": int(sum(c["road_found"] for c in cl)),
                "centroid_err_median": round(float(np.median(e_c)), 3) if e_c.size else None,
                "centroid_err_mean": round(float(np.mean(e_c)), 3) if e_c.size else None,
                "box_err_median": round(float(np.median(e_b)), 3) if e_b.size else None,
                "box_err_mean": round(float(np.mean(e_b)), 3) if e_b.size else None,
            }
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA)
    ap.add_argument("--frames", type=int, default=5, help="simulated frames per scenario")
    ap.add_argument("--sensors", nargs="+", default=["HDL-64E", "RS-M1x2"])
    ap.add_argument("--no-sim", action="store_true")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument(
        "--set",
        nargs="*",
        default=[],
        metavar="KEY=VALUE",
        help="LidarConfig overrides (YAML values), e.g. --set max_step=0.25",
    )
    args = ap.parse_args(argv)
    import yaml

    overrides = {k: yaml.safe_load(v) for k, v in (kv.split("=", 1) for kv in args.set)}

    results: dict = {}
    if (args.data / "kitti").is_dir():
        k = kitti_frame0(args.data, overrides)
        results["kitti_0000_000000"] = k
        lab = k["labels"]
        print("## KITTI tracking 0000 frame 0 (real HDL-64E scan, ego = IMU frame)")
        print(f"labelled within 40 m: {lab}")
        print(
            "| position | clusters | Car hit<=1m | Van hit<=1m | Pedestrian hit<=1m "
            "| Cyclist hit<=1m | median err of hits (car / ped) | FOV<=40m clusters "
            "| on no labelled object |"
        )
        print("|---|---|---|---|---|---|---|---|---|")
        for p, r in k["positions"].items():
            med = "/".join(
                "-" if r[t]["median_err_hits"] is None else f"{r[t]['median_err_hits']:.2f}"
                for t in ("Car", "Pedestrian")
            )
            print(
                f"| {p} | {r['n_clusters']} | {r['Car']['hit_1m']}/{r['Car']['n']} "
                f"| {r['Van']['hit_1m']}/{r['Van']['n']} "
                f"| {r['Pedestrian']['hit_1m']}/{r['Pedestrian']['n']} "
                f"| {r['Cyclist']['hit_1m']}/{r['Cyclist']['n']} | {med} "
                f"| {r['region_clusters']} | {r['region_on_no_object']} |"
            )
        for p, r in k["positions"].items():
            print(
                f"  {p}: nearest-cluster errors [m] car {r['Car']['errors']} "
                f"van {r['Van']['errors']} ped {r['Pedestrian']['errors']} "
                f"cyclist {r['Cyclist']['errors']}"
            )
    else:
        print(f"(no KITTI data under {args.data}; part 1 skipped)")
    if not args.no_sim:
        s = sim_eval(args.frames, args.sensors, overrides)
        results["sim"] = s
        print()
        print(f"## Simulated scans ({args.frames} frames per scenario, fusionmot.sim)")
        print(
            "| scenario/sensor | ground P/R/F1 ours | ground P/R/F1 Patchwork++ | purity "
            "| completeness all / road users | objects | under | over | road users found "
            "| centroid err med/mean | box err med/mean |"
        )
        print("|---|---|---|---|---|---|---|---|---|---|---|")
        for key, r in s.items():
            go = "/".join(f"{v:.3f}" for v in r["ground_ours_prf"])
            gp = "/".join(f"{v:.3f}" for v in r["ground_patchwork_prf"])
            print(
                f"| {key} | {go} | {gp} | {r['purity']:.3f} | {r['completeness']:.3f} / "
                f"{r['completeness_road']:.3f} "
                f"| {r['objects']} | {r['under']} | {r['over']} "
                f"| {r['road_found']}/{r['road_users']} "
                f"| {r['centroid_err_median']}/{r['centroid_err_mean']} "
                f"| {r['box_err_median']}/{r['box_err_mean']} |"
            )
    if args.json:
        args.json.write_text(json.dumps(results, indent=2, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
