"""The mouth's fields: jaw (with the corners, lower teeth and cavity following), lip shapes, lip closing."""

from __future__ import annotations

import numpy as np

from .harmonic import _closest_on_polyline, _smoothstep


class _MouthFields:
    """Mixin of :class:`Rig`: the jaw and lip controls' displacement fields."""

    def _lip_parameter(self, upper: np.ndarray, lower: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Position along a lip contour pair: -1 at the image-left corner, +1 at the right."""
        idx = np.unique(np.r_[upper, lower])
        u = self._f0[idx, 0]
        a, b = self._f0[upper[0], 0], self._f0[upper[-1], 0]
        return idx, np.clip((u - 0.5 * (a + b)) / (0.5 * (b - a)), -1.0, 1.0)

    def _lip_cons(self, fn_upper_inner, fn_lower_inner, fn_upper_outer, fn_lower_outer,
                  perioral: float | None = None) -> dict[int, np.ndarray]:
        """Constraints on the four lip contours from functions ``fn(s, t)``.

        ``s`` runs from -1 to 1 between each contour's own corners (so vertical
        profiles vanish or agree at the corners); ``t`` is the horizontal offset
        from the mouth centre in outer half-widths, the same for all contours
        (so horizontal moves ``a * t`` scale the mouth uniformly, without
        squeezing the lip between the inner and outer corners).

        With ``perioral`` set, the ring of skin around the lips is driven too, at
        that fraction of its nearest outer-lip node's travel: left free, the
        skin next to a moving mouth corner would take all the strain.
        """
        g, s, t = self._groups, self._s, self._t
        cons: dict[int, np.ndarray] = {}
        # lower contours first so the shared corner nodes take the upper contours' value
        # (both give the same value at s = +-1 by construction)
        for idx, fn in ((g.lower_outer, fn_lower_outer), (g.lower_inner, fn_lower_inner),
                        (g.upper_outer, fn_upper_outer), (g.upper_inner, fn_upper_inner)):
            for i in idx:
                cons[int(i)] = np.asarray(fn(s[i], t[i]), dtype=np.float64)
        if perioral is not None:
            outer = np.r_[g.upper_outer, g.lower_outer]
            f0 = self._f0
            for i in g.perioral:
                j = outer[np.argmin(np.linalg.norm(f0[outer] - f0[i], axis=1))]
                cons[int(i)] = perioral * cons[int(j)]
        return cons

    def _mouth_region(self) -> tuple[np.ndarray, np.ndarray]:
        """(free, fixed) skin nodes for the lip controls: around the mouth, below the nose."""
        g, f0 = self._groups, self._f0
        near = np.linalg.norm(f0 - self._mouth_centre, axis=1) < 0.95
        below = f0[:, 1] > self._v_nose - 0.05
        blocked = np.zeros(self._n, bool)
        blocked[np.r_[g.nose, g.eyes_all, g.jaw, g.margin, g.border]] = True
        free = self._skin_idx(near & below & ~blocked)
        fixed = np.setdiff1d(np.flatnonzero(self._skin), free)
        return free, fixed

    def _jaw_field(self) -> tuple[np.ndarray, np.ndarray]:
        """The jaw's rotation, (linear, arc) fields (N, 2) in face units: pose += jaw * linear + jaw**2 * arc.

        The mandible turns by ``theta`` about the joints' axis (``jaw_pivot`` below the
        eye line).  A jaw-borne node at depth ``z`` in front of the axis and height
        ``y`` moves, seen from the front, by ``z sin(theta) - (y - y_pivot)(1 - cos(theta))``
        down the face: ``sin(theta) = jaw_open * sin(theta_1)`` gives the linear part,
        ``1 - cos(theta) ~ jaw_open**2 * (1 - cos(theta_1))`` the arc (exact at 0 and 1).
        The depth is a parabola across the face, ``jaw_depth_chin`` at the centre line
        down to ``jaw_depth_angle`` at the jaw angles (iBUG 4/12) and beyond.

        Jaw-borne: the chin, the jaw outline (fading in from the nose line to the jaw
        angle, so nothing above the nose moves), the lower lip and, part way, the
        mouth corners, and the lower teeth (rigidly: a foreshortened rotation, an
        affine map).  Both lower lip contours take the same share at the same
        horizontal position, so the lower lip keeps its height and its texture.
        The rest of the skin below the nose (cheeks, neck, surround) is a harmonic
        fill to the image border, so the neck under the chin follows part way and
        the stretch spreads over the chin, the jaw line and the neck.
        """
        cfg, g, f0, ib = self.config, self._groups, self._f0, self.wireframe.ibug68
        c = cfg.corner_follow
        sin1 = cfg.jaw_drop / cfg.jaw_depth_chin
        rise1 = 1.0 - np.sqrt(1.0 - sin1 * sin1)
        x_mid = float(self._mouth_centre[0])
        half = max(0.5 * float(f0[ib[12], 0] - f0[ib[4], 0]), 0.1)  # jaw angle to centre line
        bowl = np.clip(1.0 - ((f0[:, 0] - x_mid) / half) ** 2, 0.0, 1.0)
        depth = cfg.jaw_depth_angle + (cfg.jaw_depth_chin - cfg.jaw_depth_angle) * bowl
        lin = depth * sin1  # (N,) per unit jaw_open
        arc = -(f0[:, 1] - cfg.jaw_pivot) * rise1  # (N,) at jaw_open=1, times jaw_open**2

        # the lower lip's share of the jaw's motion by horizontal position: 1 at the centre, c from
        # the inner corners out (so the thin corners of the lips move as one piece)
        t = self._t
        t_in = max(0.5 * float(t[g.lower_inner[-1]] - t[g.lower_inner[0]]), 0.2)

        def share(tt, outer=False):
            inner = 1.0 - (1.0 - c) * min((tt / t_in) ** 2, 1.0)
            if not outer:
                return inner
            # the outer contour keeps a little more drop towards the corners (the thin corner
            # stays unfolded when the closing lips pull the lower lip up), half way to a share
            # by the outer contour's own position
            return 0.5 * (inner + 1.0 - (1.0 - c) * min(tt * tt, 1.0))

        cons_l: dict[int, np.ndarray] = {}
        cons_a: dict[int, np.ndarray] = {}

        def put(i, w):
            cons_l[int(i)] = np.array([0.0, w * lin[i]])
            cons_a[int(i)] = np.array([0.0, w * arc[i]])

        # the jaw line: most at the chin, fading in below the nose line, none at or above it
        v_angle = max(float(f0[[ib[4], ib[12]], 1].mean()), self._v_nose + 0.05)
        wj = _smoothstep(self._v_nose, v_angle, f0[g.jaw, 1])
        for i, w in zip(g.jaw, wj):
            put(i, w)
        chin = self.wireframe.groups.get("chin", np.zeros(0, np.int64))
        for i in chin:
            if int(i) not in cons_l and f0[i, 1] > self._v_nose:
                put(i, 1.0)
        # the lips ride on the front of the mandible (the chin's depth), the lower lip and the
        # skin just below it by a share by horizontal position, the same for the inner and
        # outer contour, so the lower lip keeps its height
        front = cfg.jaw_drop

        def put_front(i, w, at=None):
            at = i if at is None else at
            cons_l[int(i)] = np.array([0.0, w * front])
            cons_a[int(i)] = np.array([0.0, w * arc[at]])

        v_corners = float(f0[[g.upper_outer[0], g.upper_outer[-1]], 1].mean())
        for i in g.perioral:
            if f0[i, 1] > v_corners and abs(t[i]) < 0.8 * t_in:  # below the lower lip, not beside the corners
                put_front(i, share(t[i], True))
        for idx, outer in ((g.lower_outer, True), (g.lower_inner, False)):
            for i in idx:
                put_front(i, share(t[i], outer))
        # upper contours: only their corners go down with the jaw, by the corner's share
        for idx in (g.upper_outer, g.upper_inner):
            s = self._s[idx]
            for k, i in enumerate(idx):
                corner = idx[0] if s[k] < 0 else idx[-1]
                put_front(i, s[k] * s[k] * share(t[corner]), at=corner)
        above = self._skin & (f0[:, 1] <= self._v_nose)
        fixed = np.r_[np.flatnonzero(above), g.nose, g.eyes_all, g.border]
        free = self._skin_idx(~above)
        out_l = self._fill(cons_l, fixed, free)
        out_a = self._fill(cons_a, fixed, free)
        # the lower teeth turn rigidly with the mandible, at the depth of the chin's centre line
        lt = g.lower_teeth
        out_l[lt] = (0.0, cfg.jaw_drop)
        out_a[lt, 0] = 0.0
        out_a[lt, 1] = arc[lt]
        return out_l, out_a

    def _lip_width_field(self) -> np.ndarray:
        a = self.config.lip_width
        f = lambda s, t: (a * t, 0.0)  # noqa: E731 - the mouth widens about its centre
        return self._fill(self._lip_cons(f, f, f, f, perioral=self._peri), *self._mouth_region()[::-1])

    def _lip_round_field(self) -> np.ndarray:
        cfg = self.config
        a, pr = cfg.round_in, cfg.round_protrude
        cons = self._lip_cons(
            lambda s, t: (-a * t, -0.5 * pr * (1 - s * s)),
            lambda s, t: (-a * t, 0.8 * pr * (1 - s * s)),
            lambda s, t: (-a * t, -pr * (1 - s * s)),
            lambda s, t: (-a * t, 1.2 * pr * (1 - s * s)),
            perioral=self._peri,
        )
        return self._fill(cons, *self._mouth_region()[::-1])

    def _upper_raise_field(self) -> np.ndarray:
        r = self.config.upper_raise
        z = lambda s, t: (0.0, 0.0)  # noqa: E731
        cons = self._lip_cons(lambda s, t: (0.0, -r * (1 - s * s)), z, lambda s, t: (0.0, -0.65 * r * (1 - s * s)), z,
                               perioral=self._peri)
        return self._fill(cons, *self._mouth_region()[::-1])

    def _lower_drop_field(self) -> np.ndarray:
        d = self.config.lower_drop
        z = lambda s, t: (0.0, 0.0)  # noqa: E731
        cons = self._lip_cons(z, lambda s, t: (0.0, d * (1 - s * s)), z, lambda s, t: (0.0, 0.6 * d * (1 - s * s)),
                               perioral=self._peri)
        return self._fill(cons, *self._mouth_region()[::-1])

    def _smile_field(self) -> np.ndarray:
        cfg = self.config
        # mostly the corners; the lift by horizontal position t (shared by all four contours), not by
        # each contour's own s: nodes above each other rise together, so the thin wedge between
        # the inner and outer lip corners is carried, not squashed (by s it folded on fitted faces)
        f = lambda s, t: (cfg.smile_out * t * abs(t), -cfg.smile_up * min(t * t, 1.0))  # noqa: E731
        return self._fill(self._lip_cons(f, f, f, f, perioral=self._peri), *self._mouth_region()[::-1])

    def _lip_close_fields(self) -> np.ndarray:
        """Scalar fields (N, P): displacement per unit gap of each inner-lip pair."""
        cfg, g, s = self.config, self._groups, self._s
        up, lo = g.lip_pairs
        a = cfg.close_upper_share
        free, fixed = self._mouth_region()
        s_pairs = s[up]
        # hat functions over the pairs, zero at the corners, interpolate onto the outer contours
        knots = np.r_[-1.0, s_pairs, 1.0]
        phis = []
        for k in range(len(up)):
            e = np.zeros(len(knots))
            e[k + 1] = 1.0
            cons: dict[int, np.ndarray] = {}
            for i in g.lower_outer:
                cons[int(i)] = np.array([-0.5 * (1 - a) * np.interp(s[i], knots, e), 0.0])
            for i in g.upper_outer:
                cons[int(i)] = np.array([0.5 * a * np.interp(s[i], knots, e), 0.0])
            for i in np.r_[g.upper_inner, g.lower_inner]:
                cons[int(i)] = np.zeros(2)
            cons[int(up[k])] = np.array([a, 0.0])
            cons[int(lo[k])] = np.array([-(1.0 - a), 0.0])
            phis.append(self._fill(cons, fixed, free)[:, 0])
        return np.stack(phis, axis=1)

    def _cavity_map(self) -> np.ndarray:
        """(n_cavity, N): each cavity ring node rides on the lips, between the inner and outer contours.

        A ring node at rest sits between its closest points on the inner and
        the outer lip contour of its half of the mouth, a fraction ``b`` of the
        way out.  Posed, it stays that fraction of the way between the same two
        contour points (each interpolated between its two contour nodes), so it
        stays inside the lip and the ring keeps covering the lips' opening.
        """
        g, p0 = self._groups, self.wireframe.nodes.astype(np.float64)
        m = np.zeros((len(g.cavity), self._n))
        ring = []
        for r, c in enumerate(g.cavity):
            if c in g.cavity_centre:
                continue
            upper = c in g.cavity_upper
            inner = g.upper_inner if upper else g.lower_inner
            outer = g.upper_outer if upper else g.lower_outer
            wi, qi = _closest_on_polyline(p0, inner, p0[c])
            wo, qo = _closest_on_polyline(p0, outer, p0[c])
            span = np.linalg.norm(qo - qi)
            b = float(np.clip(np.linalg.norm(p0[c] - qi) / span, 0.0, 1.0)) if span > 1e-9 else 0.5
            for (j, w) in wi:
                m[r, j] += (1.0 - b) * w
            for (j, w) in wo:
                m[r, j] += b * w
            ring.append(r)
        for r, c in enumerate(g.cavity):
            if c in g.cavity_centre:
                m[r] = m[ring].mean(axis=0)
        return m
