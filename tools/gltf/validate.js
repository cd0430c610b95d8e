// Validates a .glb with the Khronos glTF validator; exits 1 on any error.
//   npm install --prefix tools/gltf gltf-validator@2.0.0-dev.3.10
//   node tools/gltf/validate.js samples/chair_0000_0.glb
const fs = require('fs');
const validator = require('gltf-validator');
const path = process.argv[2];
const data = new Uint8Array(fs.readFileSync(path));
validator.validateBytes(data).then((report) => {
  console.log(JSON.stringify({errors: report.issues.numErrors, warnings: report.issues.numWarnings, infos: report.issues.numInfos,
    messages: report.issues.messages.slice(0, 10)}, null, 1));
  process.exit(report.issues.numErrors > 0 ? 1 : 0);
}).catch((e) => { console.error(e); process.exit(2); });
