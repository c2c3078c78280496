// The parts of three.js the viewer uses, bundled by `npm run vendor` into vendor/three-bundle.js
// so the page needs no CDN and no build step at run time.
export {
  AnimationMixer,
  Box3,
  Color,
  CylinderGeometry,
  DirectionalLight,
  GridHelper,
  Group,
  HemisphereLight,
  Mesh,
  MeshStandardMaterial,
  PerspectiveCamera,
  Quaternion,
  Scene,
  SphereGeometry,
  Vector3,
  WebGLRenderer,
} from 'three';
export { BVHLoader } from 'three/examples/jsm/loaders/BVHLoader.js';
export { OrbitControls } from 'three/examples/jsm/controls/OrbitControls.js';
