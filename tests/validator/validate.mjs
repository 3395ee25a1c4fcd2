// Prints the Khronos glTF-Validator report of one .gltf/.glb file as JSON: node validate.mjs FILE
import fs from "node:fs";
import path from "node:path";
import { createRequire } from "node:module";

const require = createRequire(import.meta.url);
const validator = require("gltf-validator");
const file = process.argv[2];
const bytes = fs.readFileSync(file);
const report = await validator.validateBytes(new Uint8Array(bytes), {
  uri: path.basename(file),
  maxIssues: 1000,
  externalResourceFunction: (uri) =>
    fs.promises.readFile(path.resolve(path.dirname(file), decodeURIComponent(uri))),
});
console.log(JSON.stringify(report.issues));
