// Loads a GLB with three.js's GLTFLoader in a real browser and reports what a viewer shows:
// the meshes, the skin's vertex and morph target counts, the clips, any page errors, and at
// each requested fraction of the clip two renders: one with the file's own materials (a
// screenshot), one with every layer in a flat colour of its own (skin green, bone blue,
// muscle red, tissue yellow) whose pixels are counted, from the left and from the right.
// The report is written as JSON into <pre id="result">, for `chromium --dump-dom`.
import * as THREE from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';

const out = { errors: [] };
window.addEventListener('error', (e) => out.errors.push(String(e.message)));
window.addEventListener('unhandledrejection', (e) => out.errors.push(String(e.reason)));
const report = () => {
  document.getElementById('result').textContent = JSON.stringify(out);
  document.title = 'done';
};

const params = new URLSearchParams(location.search);
const file = params.get('file');
const fractions = (params.get('at') || '').split(',').filter((s) => s !== '').map(Number);
const W = 480;
const H = 320;

const FLAT = { skin: 0x00ff00, bone: 0x0000ff, muscle: 0xff0000, tissue: 0xffff00 };
const layerOf = (name) => {
  for (const layer of Object.keys(FLAT)) {
    if (name === layer || name.startsWith(layer + ':')) return layer;
  }
  return null;
};

async function main() {
  const renderer = new THREE.WebGLRenderer({ antialias: false, preserveDrawingBuffer: true });
  renderer.setSize(W, H);
  renderer.setPixelRatio(1);
  document.body.appendChild(renderer.domElement);
  const gltf = await new GLTFLoader().loadAsync(file);
  const scene = new THREE.Scene();
  scene.add(gltf.scene);
  const meshes = [];
  gltf.scene.traverse((o) => {
    if (o.isMesh) meshes.push(o);
  });
  out.meshes = meshes.length;
  const skin = meshes.find((m) => m.name === 'skin');
  out.skin = skin && {
    vertices: skin.geometry.attributes.position.count,
    morph_targets: (skin.geometry.morphAttributes.position || []).length,
    skinned: !!skin.isSkinnedMesh,
  };
  out.layers = {};
  for (const m of meshes) {
    const l = layerOf(m.material.name) || 'other';
    out.layers[l] = (out.layers[l] || 0) + 1;
  }
  out.animations = gltf.animations.map((a) => ({ name: a.name, duration: a.duration }));
  // Each layer of components hangs under a node of its own, which a viewer hides.
  out.groups = {};
  const groups = [];
  for (const g of ['bones', 'muscles', 'tissue', 'markers']) {
    const node = gltf.scene.getObjectByName(g);
    if (!node) continue;
    if (g !== 'markers') groups.push(node);
    const inside = {};
    node.traverse((o) => {
      if (o.isMesh) {
        const l = layerOf(o.material.name) || 'other';
        inside[l] = (inside[l] || 0) + 1;
      }
    });
    out.groups[g] = inside;
  }

  const own = new Map(meshes.map((m) => [m, m.material]));
  const flat = new Map(
    meshes.map((m) => [m, new THREE.MeshBasicMaterial({ color: FLAT[layerOf(m.material.name)] ?? 0xffffff })]),
  );
  scene.add(new THREE.HemisphereLight(0xffffff, 0x444444, 2.0));
  const sun = new THREE.DirectionalLight(0xffffff, 2.0);
  sun.position.set(3, 5, 2);
  scene.add(sun);

  const mixer = new THREE.AnimationMixer(gltf.scene);
  const clip = gltf.animations[0];
  if (clip) mixer.clipAction(clip).play();
  // The camera frames the skin at rest and follows the body's travel.
  gltf.scene.updateMatrixWorld(true);
  const box = new THREE.Box3().setFromObject(skin || gltf.scene);
  const size = box.getSize(new THREE.Vector3());
  const radius = 0.5 * Math.max(size.y, size.z) * 1.25;
  const camera = new THREE.OrthographicCamera(-radius * W / H, radius * W / H, radius, -radius, 0.01, 100);
  // three.js drops the ':' of node names (a reserved character of its property paths).
  const top = gltf.scene.children.find((o) => o.name.startsWith('canter')) || gltf.scene;
  const rest = box.getCenter(new THREE.Vector3()).sub(top.position);

  out.frames = [];
  const gl = renderer.getContext();
  const pixels = new Uint8Array(W * H * 4);
  // Renders the scene as it stands and counts each flat colour's pixels.
  const count = () => {
    renderer.render(scene, camera);
    gl.readPixels(0, 0, W, H, gl.RGBA, gl.UNSIGNED_BYTE, pixels);
    const counts = { skin: 0, bone: 0, muscle: 0, tissue: 0, other: 0 };
    for (let i = 0; i < pixels.length; i += 4) {
      const [r, g, b] = [pixels[i] > 127, pixels[i + 1] > 127, pixels[i + 2] > 127];
      if (!r && !g && !b) continue;
      if (!r && g && !b) counts.skin++;
      else if (!r && !g && b) counts.bone++;
      else if (r && !g && !b) counts.muscle++;
      else if (r && g && !b) counts.tissue++;
      else counts.other++;
    }
    return counts;
  };
  for (const f of fractions.length ? fractions : [0]) {
    const t = clip ? f * clip.duration : 0;
    mixer.setTime(t);
    gltf.scene.updateMatrixWorld(true);
    const centre = rest.clone().add(top.position);
    const frame = { fraction: f, time: t, views: {} };
    for (const [side, x] of [['left', 1], ['right', -1]]) {
      camera.position.set(centre.x + x * 10, centre.y, centre.z);
      camera.up.set(0, 1, 0);
      camera.lookAt(centre);
      camera.updateMatrixWorld(true);
      scene.background = new THREE.Color(0x000000);
      for (const m of meshes) m.material = flat.get(m);
      const counts = count();
      frame.views[side] = { counts, flat: renderer.domElement.toDataURL('image/png') };
      // The same with the layers' nodes hidden, as a user hides them.
      for (const g of groups) g.visible = false;
      frame.views[side].hidden = count();
      for (const g of groups) g.visible = true;
      scene.background = new THREE.Color(0xdfe6ee);
      for (const m of meshes) m.material = own.get(m);
      renderer.render(scene, camera);
      frame.views[side].shot = renderer.domElement.toDataURL('image/png');
    }
    out.frames.push(frame);
  }
}

main()
  .catch((e) => out.errors.push(String(e && e.stack ? e.stack : e)))
  .finally(report);
