// Validate a glTF/GLB file with Khronos' glTF-Validator; prints its JSON report on stdout.
// Usage: node validate.js FILE.glb   (exit 0 when the report could be made)
"use strict";
const fs = require("fs");
const validator = require("gltf-validator");
const file = process.argv[2];
const data = new Uint8Array(fs.readFileSync(file));
validator.validateBytes(data, { uri: file, maxIssues: 200 })
  .then((report) => { process.stdout.write(JSON.stringify(report)); })
  .catch((err) => { process.stderr.write(String(err) + "\n"); process.exit(2); });
