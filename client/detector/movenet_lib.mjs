// MoveNet on image files, the parts shared by the detector client
// (voxcap-detect.mjs) and the test-only real-data reference
// (bench/real_reference/movenet.mjs). No package imports here: the caller
// passes its own tfjs, so each keeps its own pinned node_modules.
import fs from 'node:fs';
import path from 'node:path';

export const kCocoNames = ['nose', 'left_eye', 'right_eye', 'left_ear', 'right_ear', 'left_shoulder',
  'right_shoulder', 'left_elbow', 'right_elbow', 'left_wrist', 'right_wrist', 'left_hip',
  'right_hip', 'left_knee', 'right_knee', 'left_ankle', 'right_ankle'];

// A graph model from the package's files, without fetch (Node has no file://).
export function fileHandler(jsonPath) {
  return {
    async load() {
      const model = JSON.parse(fs.readFileSync(jsonPath, 'utf8'));
      const specs = [];
      const buffers = [];
      for (const group of model.weightsManifest) {
        specs.push(...group.weights);
        for (const p of group.paths) buffers.push(fs.readFileSync(path.join(path.dirname(jsonPath), p)));
      }
      const all = Buffer.concat(buffers);
      return {
        modelTopology: model.modelTopology,
        weightSpecs: specs,
        weightData: all.buffer.slice(all.byteOffset, all.byteOffset + all.byteLength),
        format: model.format, generatedBy: model.generatedBy, convertedBy: model.convertedBy,
        signature: model.signature, userDefinedMetadata: model.userDefinedMetadata,
      };
    },
  };
}

// Binary PPM: "P6", width, height, maxval 255, then RGB bytes. Comments are
// not written by OpenCV and are refused here. Throws on anything else.
export function readPpm(file) {
  const b = fs.readFileSync(file);
  const header = [];
  let i = 0;
  while (header.length < 4) {
    while (i < b.length && /\s/.test(String.fromCharCode(b[i]))) ++i;
    let tok = '';
    while (i < b.length && !/\s/.test(String.fromCharCode(b[i]))) tok += String.fromCharCode(b[i++]);
    if (!tok || tok.startsWith('#')) throw new Error(`${file}: not a plain binary PPM`);
    header.push(tok);
  }
  ++i;  // the single whitespace byte after maxval
  const [magic, w, h, maxval] = [header[0], Number(header[1]), Number(header[2]), Number(header[3])];
  if (magic !== 'P6' || !(w > 0 && w <= 16384 && h > 0 && h <= 16384) || maxval !== 255)
    throw new Error(`${file}: only 8-bit P6 PPM up to 16384 pixels a side is read`);
  if (b.length - i < w * h * 3) throw new Error(`${file}: truncated`);
  return { width: w, height: h, rgb: new Uint8Array(b.buffer, b.byteOffset + i, w * h * 3) };
}

// The square box that holds the whole image ([y1, x1, y2, x2], normalised).
export function wholeBox(image) {
  const side = Math.max(image.width, image.height);
  const ph = (side - image.height) / 2, pw = (side - image.width) / 2;
  return [-ph / (image.height - 1), -pw / (image.width - 1),
          (image.height - 1 + ph) / (image.height - 1), (image.width - 1 + pw) / (image.width - 1)];
}

// A square box around the confident keypoints, 1.5x their extent, at least
// 96 pixels; null when fewer than five keypoints are confident.
export function personBox(image, kps) {
  const good = kps.filter((k) => k[2] >= 0.2);
  if (good.length < 5) return null;
  const xs = good.map((k) => k[0]), ys = good.map((k) => k[1]);
  const cx = (Math.min(...xs) + Math.max(...xs)) / 2, cy = (Math.min(...ys) + Math.max(...ys)) / 2;
  const half = Math.max(48, 0.75 * Math.max(Math.max(...xs) - Math.min(...xs), Math.max(...ys) - Math.min(...ys)));
  return [(cy - half) / (image.height - 1), (cx - half) / (image.width - 1),
          (cy + half) / (image.height - 1), (cx + half) / (image.width - 1)];
}

// The model's input of the box [y1, x1, y2, x2] (normalised, may leave the
// image: outside is black), `size` pixels square, int32. Maps a model
// coordinate (ky, kx in 0..1 of that input) back to image pixels (OpenCV's
// convention: pixel i covers [i - 0.5, i + 0.5)): cropAndResize samples
// crop pixel u at y1*(H-1) + u*(y2-y1)*(H-1)/(size-1).
export function crop(tf, image, box, size) {
  return tf.tidy(() => {
    const img = tf.tensor3d(image.rgb, [image.height, image.width, 3], 'int32').toFloat().expandDims(0);
    return tf.image.cropAndResize(img, [box], [0], [size, size], 'bilinear', 0).round().toInt();
  });
}
export function toPixels(image, box, ky, kx) {
  const [y1, x1, y2, x2] = box;
  return [(x1 + kx * (x2 - x1)) * (image.width - 1), (y1 + ky * (y2 - y1)) * (image.height - 1)];
}

// One SinglePose pass (Thunder: a 256 input) on a box: 17 x [x, y, score].
export async function singlePass(tf, model, image, box) {
  const input = crop(tf, image, box, 256);
  const out = model.execute(input).reshape([17, 3]);
  const v = await out.array();
  tf.dispose([input, out]);
  return v.map(([ky, kx, s]) => [...toPixels(image, box, ky, kx), s]);
}

// SinglePose Thunder as MoveNet's own demo runs it: the whole image, then
// twice cropped around the keypoints found (a seated person fills little of
// a 644x486 frame, and the model sees 256x256).
export async function singlePerson(tf, model, image) {
  let kps = await singlePass(tf, model, image, wholeBox(image));
  for (let k = 0; k < 2; ++k) {
    const box = personBox(image, kps);
    if (!box) break;
    kps = await singlePass(tf, model, image, box);
  }
  return kps;
}

// MultiPose Lightning on the whole image (padded square, `size` a multiple
// of 32): up to 6 people, each 17 x [x, y, score] and a person score.
export async function multiPerson(tf, model, image, size = 256) {
  const box = wholeBox(image);
  const input = crop(tf, image, box, size);
  const out = model.execute(input);
  const v = (await out.array())[0];  // [6][56]: 17 x (y, x, score), then ymin xmin ymax xmax score
  tf.dispose([input, out]);
  return v.map((p) => ({
    score: p[55],
    keypoints: Array.from({ length: 17 }, (_, k) => [...toPixels(image, box, p[3 * k], p[3 * k + 1]), p[3 * k + 2]]),
  }));
}
