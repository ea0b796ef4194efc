"""Generate assets/wireframe/face.json, facemap's DECface-style face wireframe.

Run ``python scripts/make_wireframe.py`` to regenerate it; the output is
deterministic.  The format is documented in ``facemap/wireframe.py``.

Design
------
The mesh is built around a symmetric 68-point mean face in a 512 x 512
canonical frame.  The proportions follow the average-face template that
OpenFace (Apache-2.0) published for 68-point alignment, rounded and mirrored so
that the template is exactly left-right symmetric.  Around those 68 landmark
nodes the script adds what an animated face needs:

* contours densified with a node between every two landmarks (eyes, lips, jaw,
  brows), so eyes, mouth and chin are closely spaced;
* two upper-lid rows above each lid edge: the lid closes by sliding the lash
  band (the edge row and the second row just above it) down onto the lower
  lid, while the third row, in the crease under the brow, moves a little, so
  the crease skin takes the stretch; and a row under each lower lid;
* inner and outer lip contours with the mouth opening as a hole in the skin,
  with a perioral ring for smooth stretching;
* separate nodes (own layers) for the mouth cavity, upper and lower teeth and
  both eyeballs, which the renderer draws behind the skin;
* forehead, temples, cheeks, a margin ring outside the face and a ring of
  border nodes on the frame, so the mesh covers the whole image and the face
  deforms without tearing from the background.

The skin is tiled by a constrained Delaunay triangulation (Shewchuk's
Triangle, through the ``triangle`` package) with the contours as segments and
holes at the eyes and mouth, so no triangle crosses a lid or lip line.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import cv2
import numpy as np
import triangle as tr
from scipy.interpolate import CubicSpline

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from facemap.wireframe import FORMAT, VERSION, border_ring, tile_surround  # noqa: E402
from facemap.types import signed_areas  # noqa: E402

FRAME = 512
# OpenFace-style mean 68-point face, normalised to about [0, 1] (x right, y down).
_TEMPLATE_68 = np.array([
    [0.079, 0.339], [0.083, 0.457], [0.097, 0.576], [0.122, 0.692], [0.169, 0.800], [0.240, 0.896],
    [0.326, 0.977], [0.422, 1.043], [0.532, 1.061], [0.641, 1.040], [0.738, 0.972], [0.824, 0.890],
    [0.895, 0.792], [0.939, 0.682], [0.961, 0.562], [0.971, 0.442], [0.971, 0.322],
    [0.164, 0.249], [0.218, 0.204], [0.291, 0.192], [0.367, 0.204], [0.439, 0.233],
    [0.586, 0.228], [0.660, 0.196], [0.737, 0.182], [0.813, 0.193], [0.871, 0.235],
    [0.515, 0.319], [0.516, 0.396], [0.517, 0.474], [0.518, 0.553],
    [0.434, 0.604], [0.476, 0.621], [0.521, 0.634], [0.566, 0.619], [0.607, 0.602],
    [0.252, 0.331], [0.299, 0.303], [0.356, 0.303], [0.404, 0.339], [0.353, 0.350], [0.297, 0.350],
    [0.631, 0.334], [0.679, 0.296], [0.736, 0.295], [0.783, 0.321], [0.740, 0.342], [0.685, 0.344],
    [0.353, 0.746], [0.415, 0.719], [0.478, 0.707], [0.523, 0.717], [0.570, 0.705], [0.635, 0.716],
    [0.700, 0.739], [0.639, 0.805], [0.576, 0.835], [0.525, 0.842], [0.476, 0.838], [0.414, 0.810],
    [0.380, 0.750], [0.478, 0.745], [0.523, 0.749], [0.571, 0.743], [0.672, 0.744], [0.573, 0.777],
    [0.524, 0.783], [0.478, 0.778],
])
_MIRROR = (
    list(range(16, -1, -1))
    + list(range(26, 16, -1))
    + [27, 28, 29, 30, 35, 34, 33, 32, 31]
    + [45, 44, 43, 42, 47, 46, 39, 38, 37, 36, 41, 40]
    + [54, 53, 52, 51, 50, 49, 48, 59, 58, 57, 56, 55]
    + [64, 63, 62, 61, 60, 67, 66, 65]
)


def template68() -> np.ndarray:
    """The symmetric 68-point template in canonical-frame pixels, (68, 2)."""
    t = _TEMPLATE_68.copy()
    cx = 0.5 * (t[36, 0] + t[45, 0])
    mirrored = t[_MIRROR].copy()
    mirrored[:, 0] = 2 * cx - mirrored[:, 0]
    sym = 0.5 * (t + mirrored)
    sym[:, 0] -= cx
    scale = 250.0  # about 250 px from ear to ear in the 512 frame
    out = np.empty_like(sym)
    out[:, 0] = FRAME / 2 + sym[:, 0] * scale
    out[:, 1] = 250.0 + (sym[:, 1] - 0.6) * scale
    return out


def _spline(points: np.ndarray, closed: bool = False) -> CubicSpline:
    p = np.asarray(points, dtype=np.float64)
    if closed:
        p = np.vstack([p, p[:1]])
    d = np.r_[0, np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))]
    return CubicSpline(d, p, bc_type="periodic" if closed else "not-a-knot"), d


def densify(points: np.ndarray, per: int = 1, closed: bool = False) -> np.ndarray:
    """Insert ``per`` spline points between consecutive points; keeps the originals."""
    cs, d = _spline(points, closed)
    out = []
    n = len(d) - 1
    for i in range(n):
        for k in range(per + 1):
            out.append(cs(d[i] + (d[i + 1] - d[i]) * k / (per + 1)))
    if not closed:
        out.append(cs(d[-1]))
    return np.asarray(out)


class Builder:
    def __init__(self) -> None:
        self.nodes: list[np.ndarray] = []
        self.groups: dict[str, list[int]] = {}

    def add(self, pts, *groups: str) -> list[int]:
        pts = np.atleast_2d(np.asarray(pts, dtype=np.float64))
        idx = list(range(len(self.nodes), len(self.nodes) + len(pts)))
        self.nodes.extend(pts)
        for g in groups:
            self.groups.setdefault(g, []).extend(idx)
        return idx

    def tag(self, idx, *groups: str) -> None:
        for g in groups:
            self.groups.setdefault(g, []).extend(int(i) for i in idx)

    def p(self, idx) -> np.ndarray:
        return np.asarray([self.nodes[i] for i in idx])


def build() -> dict:
    t = template68()
    b = Builder()
    ib = [-1] * 68

    def put(ib_indices, dense, per=1):
        """Add a dense contour whose every (per+1)-th node is an iBUG landmark."""
        idx = b.add(dense)
        for k, j in enumerate(ib_indices):
            ib[j] = idx[k * (per + 1)]
        return idx

    # --- jaw: 0..16 with midpoints
    jaw = put(range(17), densify(t[0:17]))
    b.tag(jaw, "jaw")
    b.tag(jaw[10:23], "chin")

    # --- forehead arc over the top from ibug 0 to 16, and an inner row
    c = 0.5 * (t[0] + t[16])
    rx = 0.5 * (t[16, 0] - t[0, 0])
    brow_top = t[17:27, 1].min()
    ry = (c[1] - brow_top) + 0.55 * rx
    ang = np.linspace(np.pi, 0, 17)[1:-1]
    arc = np.c_[c[0] + rx * np.cos(ang) * 1.0, c[1] - ry * np.sin(ang)]
    arc_idx = b.add(arc, "forehead", "forehead_top")
    ang2 = np.linspace(np.pi, 0, 11)[1:-1]
    ry2 = (c[1] - brow_top) + 0.25 * rx
    row = np.c_[c[0] + 0.78 * rx * np.cos(ang2), c[1] - ry2 * np.sin(ang2)]
    b.add(row, "forehead")
    b.groups["face_outline"] = list(jaw) + list(reversed(arc_idx))

    # --- brows
    for side, rng in (("l", range(17, 22)), ("r", range(22, 27))):
        idx = put(list(rng), densify(t[list(rng)]))
        b.tag(idx, f"brow_{side}")
        # a row just above the brow so raising it stretches skin, not the brow itself
        up = densify(t[list(rng)])[1:-1:2] - np.array([0, 0.09 * rx])
        b.add(up, f"brow_{side}_upper", "forehead")

    # --- eyes
    eye_ids = {"l": (36, 37, 38, 39, 40, 41), "r": (42, 43, 44, 45, 46, 47)}
    eye_holes = []
    eyeballs = {}
    for side, (o, u1, u2, i_, l1, l2) in eye_ids.items():
        if side == "r":  # iBUG 42 is the inner corner of the image-right eye
            o, u1, u2, i_, l1, l2 = 45, 44, 43, 42, 47, 46
        upper = densify(t[[o, u1, u2, i_]])  # 7 points, corner to corner
        lower = densify(t[[i_, l1, l2, o]])  # 7 points, back again
        up_idx = b.add(upper)
        ib[o], ib[u1], ib[u2], ib[i_] = up_idx[0], up_idx[2], up_idx[4], up_idx[6]
        lo_mid = b.add(lower[1:-1])
        ib[l1], ib[l2] = lo_mid[1], lo_mid[3]
        corners = [up_idx[0], up_idx[6]]
        lower_idx = [up_idx[6]] + lo_mid + [up_idx[0]]
        b.tag(up_idx, f"eye_{side}_upper_lid")
        b.tag(lower_idx, f"eye_{side}_lower_lid")
        b.tag(corners, f"eye_{side}_corners")
        opening = up_idx + lo_mid
        b.tag(opening, f"eye_{side}_opening")
        eh = np.mean(np.abs(upper[1:-1, 1] - lower[1:-1][::-1, 1]))
        ew = np.linalg.norm(t[i_] - t[o])
        # the lash band (lid edge to row 2: the lash line and the skin just above it) slides down
        # over the eyeball nearly rigidly; the crease row (row 3, under the brow) moves a little, so
        # the closing lid's stretch goes into the crease skin between them, which is what unfolds
        row2 = upper[1:-1] - np.array([0, 0.42 * eh])
        b.add(row2, f"eye_{side}_upper_lid_row2")
        # row 3 a third of the way up to the brow line (iBUG brows run along the hair's upper
        # edge; the hair reaches down to about 0.4 of the way on low, thick brows)
        brow = t[17:22] if side == "l" else t[22:27]
        brow_y = np.interp(upper[1:-1, 0], brow[:, 0], brow[:, 1])
        row3 = np.c_[upper[1:-1, 0], upper[1:-1, 1] + 0.33 * (brow_y - upper[1:-1, 1])]
        b.add(row3, f"eye_{side}_upper_lid_row3")
        below = lower[1:-1] + np.array([0, 0.8 * eh])
        b.add(below, f"eye_{side}_below")
        out_dir = np.sign(t[o, 0] - t[i_, 0])
        canthi = np.array([t[o] + [out_dir * 0.28 * ew, -0.05 * ew], t[i_] - [out_dir * 0.22 * ew, 0]])
        b.add(canthi, f"eye_{side}_canthi")
        ctr = t[[o, u1, u2, i_, l1, l2]].mean(axis=0)
        eye_holes.append(ctr)
        poly = b.p(opening)
        ring = ctr + (poly - ctr) * np.array([1.12, 1.35])
        ball = b.add(np.vstack([ring, ctr]), f"eyeball_{side}")
        eyeballs[side] = ball

    # --- nose
    nose = [b.add(t[j])[0] for j in range(27, 36)]
    for j, k in zip(range(27, 36), nose):
        ib[j] = k
    ew = np.linalg.norm(t[39] - t[36])
    alar = np.array([t[31] + [-0.25 * ew, -0.22 * ew], t[35] + [0.25 * ew, -0.22 * ew]])
    side = np.array([t[29] + [-0.42 * ew, 0], t[29] + [0.42 * ew, 0]])
    glabella = np.array([0.5 * (t[21] + t[22]) - [0, 0.12 * ew]])
    nose_extra = b.add(np.vstack([alar, side]))
    b.groups["nose"] = nose + nose_extra
    b.add(glabella, "forehead", "glabella")

    # --- mouth: four nodes between landmarks on every lip contour (16 segments per inner lip,
    # 24 per outer), so the lip edges the viewer watches are curves, not polylines
    lip_per = 3
    outer = densify(t[48:60], per=lip_per, closed=True)  # 48 points, ibug 48.. every 4th
    outer_idx = b.add(outer)
    for k, j in enumerate(range(48, 60)):
        ib[j] = outer_idx[(lip_per + 1) * k]
    inner = densify(t[60:68], per=lip_per, closed=True)  # 32 points
    inner_idx = b.add(inner)
    for k, j in enumerate(range(60, 68)):
        ib[j] = inner_idx[(lip_per + 1) * k]
    no, ni = len(outer_idx), len(inner_idx)
    # contour groups run from the image-left corner to the image-right corner
    b.groups["upper_lip_outer"] = outer_idx[0:no // 2 + 1]
    b.groups["lower_lip_outer"] = [outer_idx[0]] + outer_idx[no - 1:no // 2 - 1:-1]
    b.groups["upper_lip_inner"] = inner_idx[0:ni // 2 + 1]
    b.groups["lower_lip_inner"] = [inner_idx[0]] + inner_idx[ni - 1:ni // 2 - 1:-1]
    b.groups["mouth_corner_l"] = [outer_idx[0], inner_idx[0]]
    b.groups["mouth_corner_r"] = [outer_idx[no // 2], inner_idx[ni // 2]]
    b.groups["mouth_corners"] = [outer_idx[0], outer_idx[no // 2], inner_idx[0], inner_idx[ni // 2]]
    mc = t[48:60].mean(axis=0)
    mw = np.linalg.norm(t[54] - t[48])
    peri = mc + (t[48:60] - mc) * np.array([1.25, 1.55])
    b.add(peri, "perioral")
    b.groups["lips"] = outer_idx + inner_idx
    b.groups["mouth_opening"] = list(inner_idx)

    # cavity: own nodes half way between the inner and outer contours, hidden at rest
    outer_at_inner = outer[np.round(np.arange(ni) * no / ni).astype(int) % no]
    cav_ring = 0.5 * (inner + outer_at_inner)
    cav_upper = b.add(cav_ring[0:ni // 2 + 1], "mouth_cavity", "mouth_cavity_upper")
    cav_lower = b.add(cav_ring[ni // 2 + 1:], "mouth_cavity", "mouth_cavity_lower")
    cav_ctr = b.add(mc + [0, 0.02 * mw], "mouth_cavity", "mouth_cavity_center")
    cav_ring_idx = cav_upper + cav_lower

    # teeth: a strip behind each lip, the middle 70 % of the mouth width
    gap_top = t[[61, 62, 63], 1].mean()
    gap_bot = t[[65, 66, 67], 1].mean()
    xs = np.linspace(mc[0] - 0.35 * mw, mc[0] + 0.35 * mw, 7)
    arch = 0.06 * mw * ((xs - mc[0]) / (0.35 * mw)) ** 2  # teeth rows curve with the arch
    ut_top = np.c_[xs, gap_top - 0.28 * mw + arch]
    ut_bot = np.c_[xs, gap_top + 0.25 * (gap_bot - gap_top) + arch]
    lt_top = np.c_[xs, gap_bot - 0.25 * (gap_bot - gap_top) - arch]
    lt_bot = np.c_[xs, gap_bot + 0.26 * mw - arch]
    ut = (b.add(ut_top, "upper_teeth", "upper_teeth_root"), b.add(ut_bot, "upper_teeth", "upper_teeth_edge"))
    lt = (b.add(lt_top, "lower_teeth", "lower_teeth_edge"), b.add(lt_bot, "lower_teeth", "lower_teeth_root"))

    # --- cheeks, temples
    for side_, jaw_k, eye_pt, nose_pt, m_pt in (("l", 2, 41, 31, 48), ("r", 14, 46, 35, 54)):
        jp = t[jaw_k]
        pts = [
            0.55 * t[jaw_k - 1 if side_ == "l" else jaw_k + 1] + 0.45 * t[eye_pt],
            0.5 * jp + 0.5 * t[nose_pt],
            0.55 * t[jaw_k + 2 if side_ == "l" else jaw_k - 2] + 0.45 * t[m_pt],
            0.6 * t[jaw_k + 3 if side_ == "l" else jaw_k - 3] + 0.4 * t[m_pt],
            0.5 * (0.5 * jp + 0.5 * t[nose_pt]) + 0.5 * (0.55 * t[jaw_k - 1 if side_ == "l" else jaw_k + 1] + 0.45 * t[eye_pt]) + [(-1 if side_ == "l" else 1) * 0.35 * ew, 0],
        ]
        b.add(np.asarray(pts), f"cheek_{side_}")
        brow_o = t[17] if side_ == "l" else t[26]
        temple = 0.5 * (brow_o + (t[0] if side_ == "l" else t[16])) + [(-1 if side_ == "l" else 1) * 0.15 * ew, 0]
        b.add(temple, f"temple_{side_}", "forehead")
    chin_pt = 0.45 * t[57] + 0.55 * t[8]
    b.add(chin_pt, "chin", "chin_center")
    for s in (-1, 1):
        b.add(0.45 * t[57 + (s if s > 0 else 0) * 0] + 0.55 * t[8] + [s * 0.45 * mw, -0.05 * mw], "chin")

    # --- margin ring and border
    fo = b.p(b.groups["face_outline"])
    fc = np.array([FRAME / 2, 0.5 * (fo[:, 1].min() + fo[:, 1].max())])
    cs, d = _spline(fo, closed=True)
    ring = cs(np.linspace(0, d[-1], 28, endpoint=False))
    ring = fc + (ring - fc) * 1.22
    margin = b.add(ring, "margin")
    border = b.add(border_ring(0, 0, FRAME, FRAME), "border")

    nodes = np.asarray(b.nodes)

    # --- skin: constrained Delaunay inside the margin ring, holes at eyes and mouth
    interior_groups = {"eyeball_l", "eyeball_r", "mouth_cavity", "upper_teeth", "lower_teeth", "border"}
    excluded = set()
    for g in interior_groups:
        excluded.update(b.groups[g])
    skin_nodes = [i for i in range(len(nodes)) if i not in excluded]
    loc = {g: i for i, g in enumerate(skin_nodes)}

    def loop(idx):
        return [(loc[idx[k]], loc[idx[(k + 1) % len(idx)]]) for k in range(len(idx))]

    def chain(idx):
        return [(loc[idx[k]], loc[idx[k + 1]]) for k in range(len(idx) - 1)]

    segs = []
    segs += loop(b.groups["eye_l_opening"]) + loop(b.groups["eye_r_opening"])
    segs += loop(inner_idx) + loop(outer_idx) + loop(margin) + loop(b.groups["face_outline"])
    for s in ("l", "r"):
        segs += chain(b.groups[f"brow_{s}"])
    holes = np.vstack(eye_holes + [t[60:68].mean(axis=0)])
    res = tr.triangulate({"vertices": nodes[skin_nodes], "segments": np.asarray(segs), "holes": holes}, "p")
    if len(res["vertices"]) != len(skin_nodes):
        raise RuntimeError("triangulation inserted Steiner points: contours intersect")
    skin = np.asarray(skin_nodes)[res["triangles"]]
    # Triangle tiles the convex hull; keep only what lies inside the margin ring.
    ring_poly = nodes[margin].astype(np.float32).reshape(-1, 1, 2)
    cent = nodes[skin].mean(axis=1)
    inside = [cv2.pointPolygonTest(ring_poly, (float(x), float(y)), False) > 0 for x, y in cent]
    skin = skin[np.asarray(inside)]

    def fan(ring_idx, ctr):
        return [[ring_idx[k], ring_idx[(k + 1) % len(ring_idx)], ctr] for k in range(len(ring_idx))]

    def strip(top, bot):
        out = []
        for k in range(len(top) - 1):
            out += [[top[k], top[k + 1], bot[k + 1]], [top[k], bot[k + 1], bot[k]]]
        return out

    layers_tris = {
        "skin": skin.tolist(),
        "mouth_cavity": fan(cav_ring_idx, cav_ctr[0]),
        "upper_teeth": strip(*ut),
        "lower_teeth": strip(*lt),
        "eyeball_l": fan(eyeballs["l"][:-1], eyeballs["l"][-1]),
        "eyeball_r": fan(eyeballs["r"][:-1], eyeballs["r"][-1]),
    }
    tris, layers = [], {}
    for name, tl in layers_tris.items():
        tl = np.asarray(tl, dtype=np.int64)
        a = signed_areas(nodes, tl)
        tl[a < 0] = tl[a < 0][:, [0, 2, 1]]
        layers[name] = list(range(len(tris), len(tris) + len(tl)))
        tris.extend(tl.tolist())
    tris_arr = np.asarray(tris)
    sur = tile_surround(nodes, np.asarray(margin), np.asarray(border))
    layers["surround"] = list(range(len(tris), len(tris) + len(sur)))
    tris_arr = np.vstack([tris_arr, sur])

    if min(ib) < 0:
        raise RuntimeError(f"iBUG points without a node: {[k for k, v in enumerate(ib) if v < 0]}")
    groups = {k: [int(i) for i in v] for k, v in sorted(b.groups.items())}
    return {
        "format": FORMAT,
        "version": VERSION,
        "frame": {"width": FRAME, "height": FRAME},
        "nodes": np.round(nodes, 3).tolist(),
        "triangles": tris_arr.astype(int).tolist(),
        "layers": layers,
        "groups": groups,
        "ibug68": [int(i) for i in ib],
    }


def main() -> None:
    data = build()
    out = ROOT / "assets" / "wireframe" / "face.json"
    out.write_text(json.dumps(data, separators=(",", ":")) + "\n")
    print(f"wrote {out}: {len(data['nodes'])} nodes, {len(data['triangles'])} triangles, "
          f"{len(data['groups'])} groups")


if __name__ == "__main__":
    main()
