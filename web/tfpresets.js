// tfpresets.js - the library of named transfer functions the viewer offers for any volume, as
// Slicer's and ParaView's preset lists do: CT ones in Hounsfield units (3D Slicer's CT-Bone,
// CT-Muscle, CT-Lung, and a skin surface), MR ones over the volume's own value range (MR
// intensities have no absolute scale: a point at fraction f of the range sits at
// lo + f (hi - lo)). Opacities are per unit_distance world units (millimetres for patient
// volumes), VTK's ScalarOpacityUnitDistance. Pure data and functions: Node's tests import it.

// Each: {id, name, kind: 'ct' (values in HU) | 'mr' (values as fractions of the range),
// color: [[v, r, g, b], ...], opacity: [[v, a], ...], unit_distance, shading (or null)}.
export const TF_PRESETS = [
  {
    id: 'ct-bone', name: 'CT bone', kind: 'ct', unit_distance: 1,
    color: [[-1000, 0, 0, 0], [-16, 0.73, 0.25, 0.3], [641, 0.91, 0.82, 0.55], [3071, 1, 1, 1]],
    opacity: [[-1000, 0], [-16, 0], [641, 0.72], [3071, 0.71]],
    shading: { ambient: 0.1, diffuse: 0.9, specular: 0.2, specular_power: 10 },
  },
  {
    id: 'ct-skin', name: 'CT skin', kind: 'ct', unit_distance: 1,
    color: [[-1000, 0, 0, 0], [-500, 0.55, 0.25, 0.15], [-100, 0.88, 0.6, 0.45], [200, 0.95, 0.75, 0.62], [500, 1, 0.98, 0.9], [3000, 1, 1, 1]],
    opacity: [[-1000, 0], [-600, 0], [-300, 0.3], [200, 0.45], [3000, 0.6]],
    shading: { ambient: 0.15, diffuse: 0.8, specular: 0.15, specular_power: 12 },
  },
  {
    id: 'ct-soft', name: 'CT soft tissue', kind: 'ct', unit_distance: 1,
    color: [[-1000, 0, 0, 0], [-155, 0.55, 0.25, 0.15], [218, 0.88, 0.6, 0.29], [420, 1, 0.94, 0.95], [3071, 0.83, 0.66, 1]],
    opacity: [[-1000, 0], [-155, 0], [218, 0.68], [420, 0.83], [3071, 0.8]],
    shading: { ambient: 0.2, diffuse: 1, specular: 0, specular_power: 1 },
  },
  {
    id: 'ct-lung', name: 'CT lung', kind: 'ct', unit_distance: 1,
    color: [[-1000, 0.3, 0.3, 1], [-600, 0, 0, 1], [-530, 0.13, 0.41, 1], [-460, 0.78, 0.6, 0.54], [-400, 0.9, 0.23, 0.15], [2952, 1, 0.46, 0.46]],
    opacity: [[-1000, 0], [-600, 0], [-599, 0.15], [-400, 0.15], [-399, 0], [2952, 0]],
    shading: { ambient: 0.3, diffuse: 0.6, specular: 0.5, specular_power: 1 },
  },
  {
    id: 'mr-default', name: 'MR default', kind: 'mr', unit_distance: 1,
    color: [[0, 0, 0, 0], [0.02, 0.17, 0, 0], [0.04, 0.4, 0.15, 0.08], [0.12, 0.78, 0.61, 0.38], [0.21, 0.85, 0.84, 0.79], [1, 1, 1, 1]],
    opacity: [[0, 0], [0.02, 0], [0.04, 0.015], [0.12, 0.03], [0.21, 0.04], [1, 0.05]],
    shading: { ambient: 0.2, diffuse: 1, specular: 0, specular_power: 1 },
  },
  {
    id: 'mr-t1-brain', name: 'MR T1 brain', kind: 'mr', unit_distance: 1,
    color: [[0, 0, 0, 0], [0.25, 0.55, 0.35, 0.3], [0.45, 0.9, 0.7, 0.65], [0.65, 1, 0.92, 0.85], [1, 1, 1, 1]],
    opacity: [[0, 0], [0.3, 0], [0.45, 0.04], [0.6, 0.12], [1, 0.2]],
    shading: { ambient: 0.15, diffuse: 0.8, specular: 0.2, specular_power: 10 },
  },
];

const r6 = (x) => Number(x.toPrecision(6));

// The preset's transfer function for a volume whose values span [lo, hi] (MR presets are laid
// over that range; CT presets are in HU and are clipped to nothing). {tf, shading}.
export function presetTF(p, lo, hi) {
  const at = p.kind === 'mr' && hi > lo ? (v) => r6(lo + v * (hi - lo)) : (v) => v;
  return {
    tf: {
      color: p.color.map(([v, r, g, b]) => [at(v), r, g, b]),
      opacity: p.opacity.map(([v, a]) => [at(v), a]),
      unit_distance: p.unit_distance,
    },
    shading: p.shading ? { ...p.shading } : null,
  };
}

// A default transfer function for a volume of range [lo, hi] (the editor's start): a ramp over
// the upper half, faint, grey to white.
export function defaultTF(lo, hi) {
  const w = hi > lo ? hi - lo : 1;
  return {
    color: [[lo, 0.3, 0.3, 0.3], [r6(lo + 0.5 * w), 0.9, 0.7, 0.6], [r6(lo + w), 1, 1, 1]],
    opacity: [[lo, 0], [r6(lo + 0.4 * w), 0], [r6(lo + w), 0.2]],
    unit_distance: 1,
  };
}

// Piecewise-linear evaluation of points [[v, ...values]] at x (constant beyond the ends), as
// the server does (README "What the fields mean").
export function evalPoints(points, x) {
  if (!points.length) return [];
  if (x <= points[0][0]) return points[0].slice(1);
  for (let i = 1; i < points.length; i++) {
    const [v1] = points[i];
    if (x <= v1) {
      const p0 = points[i - 1], p1 = points[i];
      const t = v1 > p0[0] ? (x - p0[0]) / (v1 - p0[0]) : 1;
      return p0.slice(1).map((a, k) => a + (p1[k + 1] - a) * t);
    }
  }
  return points[points.length - 1].slice(1);
}
