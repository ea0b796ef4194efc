"""Self-reenactment on the corpus's franck.mp4: how close does the puppet come to the real frames?

Usage: python bench/reenact.py [--video franck.mp4] [--frames 300] [--out DIR] [--stills 40,120,200]
       [--ridge R] [--shaper-ridge R] [--blend-ridge R] [--no-calibrate] [--no-turn] [--no-detail] [--warp-parts]

The first frame is written to a PNG and fitted (``facemap.fit`` through the
fit cache); frames 0..N are tracked (frame 0 is the neutral) and drive the
fitted face (``facemap puppet``'s pipeline: calibrate, retarget, One Euro,
render, encode to MP4 and decode again).  Frames 1..N of each candidate are
compared with the real frames on the mouth region:

* every frame (real or candidate) is tracked by the same Face Mesh tracker and
  brought to a canonical face by a similarity of its *own* stable landmarks
  (eye corners, nose), eye distance 100 px; the 128 x 96 px box around the
  neutral's mouth is cut out there;
* SSIM (``skimage.metrics.structural_similarity``, grey, default 7 x 7
  window) and PSNR (RGB) of the boxes;
* mouth-shape LMD: iBUG points 48-67 of the candidate and of the real frame,
  each centred on its mean, mean point distance over the real frame's eye
  distance; on the closed frames also by part (corners, outer and inner
  lips, upper and lower), so what does not follow is named.

Each row is split by the real frame's mouth opening (inner lips, iBUG 62-66,
over the eye distance): *closed* below ``OPEN`` (0.02), *open* above, so the
lips' shape (closed frames) and the interior's look (open frames) are told
apart.

Rows: the puppet; the puppet's controls alone (the same control track
without its shape detail, :mod:`facemap.rig.detail`); the still photo (frame 0 shown throughout); a plain
piecewise-affine warp of the photo to each real frame's 68 landmarks (cv2
per-triangle warps over a Delaunay triangulation of the 68 points and the
image's border; no mouth interior); the perfect copy (the real frames
re-encoded with the puppet's encoder settings).  With ``--warp-parts``, the
warp again with only the mouth's 20 points moved as tracked (the rest of the
face carried rigidly by the stable points' similarity, as the rig's head
controls carry it), and with the mouth's and the jaw line's: how much of the
warp's lead is the lips' shape and how much the rest of the face.

References
----------
Z. Wang, A. C. Bovik, H. R. Sheikh and E. P. Simoncelli, "Image quality
assessment: from error visibility to structural similarity", IEEE TIP 13(4), 2004 (SSIM).
L. Chen et al., "Lip Movements Generation at a Glance", ECCV 2018 (LMD).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != HERE]  # keep `import render` the package
sys.path.insert(0, str(ROOT))
from scipy.spatial import Delaunay
from skimage.metrics import peak_signal_noise_ratio, structural_similarity

from facemap.video.export import write_mp4
from facemap.face import load_photo_and_fit
from facemap.rig.cache import cached_rig
from facemap.track import Tracker, track_frames
from facemap.track.puppet import drive, face_calibration
from facemap.track.retarget import RetargetConfig, similarity
from facemap.track.tracker import read_video_frames
from facemap.video import VideoSettings, render_video

STABLE = np.array([27, 28, 29, 30, 31, 33, 35, 36, 39, 42, 45])
MOUTH = np.arange(48, 68)
BOX = (128, 96)  # canonical mouth box, pixels at an eye distance of 100
OPEN = 0.02  # real inner-lip opening (eye distances) from which a frame counts as open


def decode(path) -> list[np.ndarray]:
    return list(read_video_frames(path))


def canonical(neutral: np.ndarray):
    """Canonical stable points (eye distance 100) and the mouth box's top-left corner there."""
    s = 100.0 / np.hypot(*(neutral[45] - neutral[36]))
    pts = (neutral - neutral[STABLE].mean(0)) * s
    mc = pts[MOUTH].mean(0)
    return pts[STABLE], mc - np.array(BOX) / 2


def mouth_crop(frame: np.ndarray, lm: np.ndarray, canon_stable: np.ndarray, corner: np.ndarray) -> np.ndarray:
    s, R, t = similarity(lm[STABLE], canon_stable)
    m = np.hstack([s * R, (t - corner)[:, None]])
    # pixel-corner coordinates to OpenCV's pixel centres
    a = m[:, :2]
    m = np.hstack([a, (m[:, 2] + a.sum(1) * 0.5 - 0.5)[:, None]])
    return cv2.warpAffine(frame, m, BOX, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def lmd_points(lm: np.ndarray, real: np.ndarray) -> np.ndarray:
    """Each mouth point's distance (20,), both mouths centred on their means, over the real eye distance."""
    a = lm[MOUTH] - lm[MOUTH].mean(0)
    b = real[MOUTH] - real[MOUTH].mean(0)
    return np.linalg.norm(a - b, axis=1) / np.hypot(*(real[45] - real[36]))


def lmd(lm: np.ndarray, real: np.ndarray) -> float:
    return float(lmd_points(lm, real).mean())


#: mouth points by part, for the closed frames' LMD by part (iBUG numbers)
PARTS = {"corners": [48, 54, 60, 64], "upper outer": [49, 50, 51, 52, 53], "lower outer": [55, 56, 57, 58, 59],
         "upper inner": [61, 62, 63], "lower inner": [65, 66, 67]}


def paw(photo: np.ndarray, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Piecewise-affine warp of `photo` taking landmarks `src` to `dst` (68 + border points)."""
    h, w = photo.shape[:2]
    border = np.array([[0, 0], [w / 2, 0], [w, 0], [w, h / 2], [w, h], [w / 2, h], [0, h], [0, h / 2]], float)
    s = np.vstack([src, border])
    d = np.vstack([dst, border])
    tri = Delaunay(d).simplices
    out = np.zeros_like(photo)
    for t in tri:
        ds, ss = d[t].astype(np.float32), s[t].astype(np.float32)
        x0, y0 = np.floor(ds.min(0)).astype(int)
        x1, y1 = np.ceil(ds.max(0)).astype(int)
        x0, y0, x1, y1 = max(0, x0), max(0, y0), min(w, x1 + 1), min(h, y1 + 1)
        if x1 <= x0 or y1 <= y0:
            continue
        m = cv2.getAffineTransform((ds - [x0, y0]).astype(np.float32), ss)  # output rect -> photo (pixel corners)
        a = m[:, :2]
        m = np.hstack([a, (m[:, 2] + a.sum(1) * 0.5 - 0.5)[:, None]])
        patch = cv2.warpAffine(photo, m, (x1 - x0, y1 - y0), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                               borderMode=cv2.BORDER_REPLICATE)
        mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
        cv2.fillConvexPoly(mask, np.round(ds - [x0, y0] - 0.5).astype(np.int32), 1)
        sub = out[y0:y1, x0:x1]
        sub[mask.astype(bool)] = patch[mask.astype(bool)]
    return out


def part_target(neutral: np.ndarray, lm: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """``lm`` at the points ``keep``; elsewhere the neutral carried by the frame's stable-point similarity.

    A warp to it moves only those points as tracked (the rest of the face
    follows the head's shift, roll and scale, as the rig's head controls do),
    so it tells what the lips alone (or the lips and the jaw line) are worth.
    """
    s, R, t = similarity(neutral[STABLE], lm[STABLE])
    out = neutral @ (s * R).T + t
    out[keep] = lm[keep]
    return out


def landmarks_of(frames: list[np.ndarray]) -> list[np.ndarray | None]:
    """Tracked landmarks of each frame (tracking frame to frame, as for the real video)."""
    tr = Tracker()
    out = []
    for f in frames:
        r = tr.step(f)
        out.append(None if r is None else r.ibug68.astype(np.float64))
    return out


def score(name, frames, real_frames, real_lm, canon, stills_dir=None, every=None):
    lms = landmarks_of(frames)
    ss, ps, ls, op, pts = [], [], [], [], []
    lost = 0
    for i in range(1, len(real_frames)):
        if lms[i] is None or real_lm[i] is None:
            lost += 1
            continue
        a = mouth_crop(frames[i], lms[i], *canon)
        b = mouth_crop(real_frames[i], real_lm[i], *canon)
        ss.append(structural_similarity(cv2.cvtColor(a, cv2.COLOR_BGR2GRAY), cv2.cvtColor(b, cv2.COLOR_BGR2GRAY),
                                        data_range=255))
        ps.append(peak_signal_noise_ratio(b, a, data_range=255))
        pts.append(lmd_points(lms[i], real_lm[i]))
        ls.append(float(pts[-1].mean()))
        r = real_lm[i]
        op.append(np.hypot(*(r[66] - r[62])) / np.hypot(*(r[45] - r[36])) >= OPEN)
    op_a, ss_a, ls_a = np.array(op, bool), np.array(ss), np.array(ls)
    split = {k: (float(ss_a[m].mean()), float(ls_a[m].mean()), int(m.sum())) if m.any() else (np.nan, np.nan, 0)
             for k, m in (("closed", ~op_a), ("open", op_a))}
    closed_pts = np.array(pts).reshape(-1, len(MOUTH))[~op_a].mean(0) if (~op_a).any() else np.full(len(MOUTH), np.nan)
    return {"name": name, "ssim": float(np.mean(ss)), "psnr": float(np.mean(ps)), "lmd": float(np.mean(ls)),
            "lost": lost, "n": len(ss), "split": split, "closed_points": closed_pts}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--video", default=str(Path.home() / ".cache/facemap/corpus/franck.mp4"))
    ap.add_argument("--frames", type=int, default=300, help="driver frames after the first (default 300)")
    ap.add_argument("--out", help="keep the videos and stills here (default: a temporary directory)")
    ap.add_argument("--shaper-ridge", type=float, help="RetargetConfig.shaper_ridge (default its default)")
    ap.add_argument("--ridge", type=float, help="RetargetConfig.ridge (default its default)")
    ap.add_argument("--blend-ridge", type=float, help="RetargetConfig.blend_ridge (default its default)")
    ap.add_argument("--no-calibrate", action="store_true", help="retarget without the tracker calibration")
    ap.add_argument("--no-turn", action="store_true", help="retarget without the head's turn and nod (head_yaw, "
                    "head_pitch): the puppet as before issue 19")
    ap.add_argument("--no-detail", action="store_true", help="retarget the controls alone (no shape detail, "
                    "facemap.rig.detail): no 'controls alone' row then")
    ap.add_argument("--warp-parts", action="store_true",
                    help="two more warp rows: only the mouth's 20 points moved, and the mouth's and jaw line's")
    ap.add_argument("--stills", default="", help="frame numbers to write side by side (real | puppet | warp)")
    a = ap.parse_args()
    out = Path(a.out) if a.out else Path(tempfile.mkdtemp(prefix="reenact-"))
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    real = list(read_video_frames(a.video, max_frames=a.frames + 1))
    fps = cv2.VideoCapture(a.video).get(cv2.CAP_PROP_FPS)
    first = out / "first.png"
    cv2.imwrite(str(first), real[0])
    photo, fit = load_photo_and_fit(first, quiet=True)
    rig = cached_rig(fit.wireframe)
    driver = track_frames(real, fps)
    real_lm = [lm.astype(np.float64) for lm in driver.ibug68]
    for i in np.flatnonzero(~driver.found):
        real_lm[i] = None
    cal = None if a.no_calibrate else face_calibration(photo, fit, rig)
    kw = {k: v for k, v in (("shaper_ridge", a.shaper_ridge), ("ridge", a.ridge), ("blend_ridge", a.blend_ridge))
          if v is not None}
    if a.no_turn:
        kw["turn"] = False
    if a.no_detail:
        kw["detail"] = False
    controls = drive(rig, driver, config=RetargetConfig(**kw), calibration=cal)
    h, w = real[0].shape[:2]
    settings = VideoSettings(fps=float(fps), size=(w // 2 * 2, h // 2 * 2))
    render_video(out / "puppet.mp4", photo, fit, controls.control_track(), duration_ms=controls.duration_ms,
                 settings=settings, rig=rig, detail=controls.detail)
    puppet = decode(out / "puppet.mp4")
    t_puppet = time.perf_counter() - t0
    alone = None
    if controls.detail is not None:  # the same controls without the shape detail: what the detail is worth
        render_video(out / "puppet_controls.mp4", photo, fit, controls.control_track(),
                     duration_ms=controls.duration_ms, settings=settings, rig=rig)
        alone = decode(out / "puppet_controls.mp4")

    still = [photo] * len(real)
    warped = [photo] + [paw(photo, real_lm[0], lm) if lm is not None else photo for lm in real_lm[1:]]
    copy_path = out / "copy.mp4"
    write_mp4(copy_path, (cv2.cvtColor(f, cv2.COLOR_BGR2RGB) for f in real), fps=float(fps), size=(w, h),
              n_frames=len(real))
    copy = decode(copy_path)

    canon = canonical(real_lm[0])
    rows = [score("puppet", puppet, real, real_lm, canon)]
    if alone is not None:
        rows.append(score("puppet, controls alone", alone, real, real_lm, canon))
    rows += [
            score("still photo", still, real, real_lm, canon),
            score("piecewise-affine warp", warped, real, real_lm, canon),
            score("perfect copy (re-encoded)", copy, real, real_lm, canon)]
    if a.warp_parts:
        for name, keep in (("warp: mouth points only", MOUTH), ("warp: mouth + jaw line", np.r_[0:17, MOUTH])):
            part = [photo] + [paw(photo, real_lm[0], part_target(real_lm[0], lm, keep)) if lm is not None else photo
                              for lm in real_lm[1:]]
            rows.append(score(name, part, real, real_lm, canon))
    if a.stills:
        for i in (int(x) for x in a.stills.split(",")):
            row = np.hstack([real[i], puppet[i]] + ([alone[i]] if alone is not None else []) + [warped[i]])
            label = "real | puppet | controls alone | warp" if alone is not None else "real | puppet | warp"
            cv2.putText(row, f"{i}: {label}", (4, 16), 0, 0.45, (0, 255, 0), 1)
            cv2.imwrite(str(out / f"still_{i:04d}.png"), cv2.resize(row, None, fx=3, fy=3, interpolation=cv2.INTER_CUBIC))
            lm = real_lm[i]
            if lm is not None:
                mc = [mouth_crop(f[i], lm_i, *canon) if lm_i is not None else np.zeros((BOX[1], BOX[0], 3), np.uint8)
                      for f, lm_i in [(real, lm), (puppet, landmarks_of(puppet[i:i + 1])[0])]
                      + ([(alone, landmarks_of(alone[i:i + 1])[0])] if alone is not None else [])
                      + [(warped, landmarks_of(warped[i:i + 1])[0])]]
                cv2.imwrite(str(out / f"mouth_{i:04d}.png"), cv2.resize(np.hstack(mc), None, fx=4, fy=4,
                                                                         interpolation=cv2.INTER_NEAREST))
    la = os.getloadavg()
    print(f"self-reenactment: {Path(a.video).name}, frames 1-{len(real) - 1} at {w}x{h}, {fps:g} fps; "
          f"puppet pipeline {t_puppet:.1f} s; load {la[0]:.2f} {la[1]:.2f} {la[2]:.2f}; out {out}")
    sc, so = rows[0]["split"]["closed"][2], rows[0]["split"]["open"][2]
    print(f"{'':28s}{'mouth SSIM':>11s}{'PSNR dB':>9s}{'mouth LMD':>11s}{'frames':>8s}"
          f"{'closed (' + str(sc) + ')':>18s}{'open (' + str(so) + ')':>18s}  SSIM/LMD")
    for r in rows:
        c, o = r["split"]["closed"], r["split"]["open"]
        print(f"{r['name']:28s}{r['ssim']:11.3f}{r['psnr']:9.2f}{r['lmd']:11.4f}{r['n']:8d}"
              f"{c[0]:11.3f}/{c[1]:.4f}{o[0]:11.3f}/{o[1]:.4f}"
              + (f"  ({r['lost']} untracked)" if r["lost"] else ""))
    print(f"closed frames' LMD by part: {'':6s}" + "".join(f"{k:>13s}" for k in PARTS))
    for r in rows:
        print(f"  {r['name']:30s}" + "".join(f"{r['closed_points'][np.subtract(v, 48)].mean():13.4f}"
                                        for v in PARTS.values()))
    c = controls.values
    names = ("jaw_open", "lip_close", "smile", "blink_l", "blink_r", "head_roll", "head_yaw", "head_pitch", "gaze_x")
    from facemap.rig.control import CONTROL_NAMES

    print("controls (min/mean/max): " + ", ".join(
        f"{n} {c[:, CONTROL_NAMES.index(n)].min():.2f}/{c[:, CONTROL_NAMES.index(n)].mean():.2f}/"
        f"{c[:, CONTROL_NAMES.index(n)].max():.2f}" for n in names))


if __name__ == "__main__":
    main()
