// make_volume.mjs OUT.nrrd - writes a small CT-like test volume (int16 Hounsfield-like values,
// 48 x 48 x 24 samples, spacing 5 x 5 x 6.5, so its box is about the real CT head's): air -1000,
// an ellipsoid of soft tissue (40) inside a skull shell (1200), superior along +z like the real
// head. Named ct-head in the test's data directory, it lets the presets of config/presets apply
// without the real data (which is not in git).
import { writeFileSync } from 'node:fs';

const [nx, ny, nz] = [48, 48, 24];
const sp = [5, 5, 6.5];
const data = Buffer.alloc(nx * ny * nz * 2);
const c = [(nx - 1) * sp[0] / 2, (ny - 1) * sp[1] / 2, (nz - 1) * sp[2] / 2];
const r = [90, 105, 65];
let o = 0;
for (let k = 0; k < nz; k++)
  for (let j = 0; j < ny; j++)
    for (let i = 0; i < nx; i++) {
      const p = [i * sp[0], j * sp[1], k * sp[2]];
      const d = Math.sqrt(p.reduce((s, x, a) => s + ((x - c[a]) / r[a]) ** 2, 0));
      const v = d > 1 ? -1000 : d > 0.88 ? 1200 : 40;
      data.writeInt16LE(v, o);
      o += 2;
    }
const head =
  'NRRD0004\n# cohray browser test volume (tests/browser/make_volume.mjs)\n' +
  `type: int16\ndimension: 3\nsizes: ${nx} ${ny} ${nz}\nspacings: ${sp.join(' ')}\n` +
  'encoding: raw\nendian: little\n\n';
writeFileSync(process.argv[2], Buffer.concat([Buffer.from(head, 'latin1'), data]));
