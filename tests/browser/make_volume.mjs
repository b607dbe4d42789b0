// make_volume.mjs OUT.nrrd - writes a small CT-like test volume (int16 Hounsfield-like values,
// 48 x 48 x 24 samples, spacing 5 x 5 x 6.5, so its box is about the real CT head's): air -1000,
// an ellipsoid of soft tissue (40) inside a skull shell (1200), superior along +z like the real
// head, and behind it (low y, the preset looks from +y) a head-rest plate (300) wider than the
// head, which the viewer's crop box must be able to take away. Named ct-head in the test's data directory, it lets the presets of config/presets apply
// without the real data (which is not in git).
// make_volume.mjs --patient OUT.mha - the same samples as a MetaImage placed in patient space
// (TransformMatrix: x toward the patient's right, y anterior, as a RAS-stored image; an
// Offset), whose AnatomicalOrientation disagrees with its matrix: the viewer then shows the
// patient axes, the named views and the loader's warning.
import { writeFileSync } from 'node:fs';

const [nx, ny, nz] = [48, 48, 24];
const sp = [5, 5, 6.5];
const data = Buffer.alloc(nx * ny * nz * 2);
const c = [(nx - 1) * sp[0] / 2, (ny - 1) * sp[1] / 2, (nz - 1) * sp[2] / 2];
const r = [70, 105, 65];
let o = 0;
for (let k = 0; k < nz; k++)
  for (let j = 0; j < ny; j++)
    for (let i = 0; i < nx; i++) {
      const p = [i * sp[0], j * sp[1], k * sp[2]];
      const d = Math.sqrt(p.reduce((s, x, a) => s + ((x - c[a]) / r[a]) ** 2, 0));
      const rest = j >= 1 && j <= 2 && k <= nz - 4;
      const v = d > 1 ? (rest ? 300 : -1000) : d > 0.88 ? 1200 : 40;
      data.writeInt16LE(v, o);
      o += 2;
    }
const patient = process.argv[2] === '--patient';
const head = patient
  ? 'ObjectType = Image\nNDims = 3\nBinaryData = True\nBinaryDataByteOrderMSB = False\n' +
    'TransformMatrix = -1 0 0 0 -1 0 0 0 1\nOffset = 117.5 117.5 -75\n' +
    'AnatomicalOrientation = RAI\n' +
    `ElementSpacing = ${sp.join(' ')}\nDimSize = ${nx} ${ny} ${nz}\nElementType = MET_SHORT\n` +
    'ElementDataFile = LOCAL\n'
  : 'NRRD0004\n# cohray browser test volume (tests/browser/make_volume.mjs)\n' +
    `type: int16\ndimension: 3\nsizes: ${nx} ${ny} ${nz}\nspacings: ${sp.join(' ')}\n` +
    'encoding: raw\nendian: little\n\n';
writeFileSync(process.argv[patient ? 3 : 2], Buffer.concat([Buffer.from(head, 'latin1'), data]));
