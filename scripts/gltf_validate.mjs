// The Khronos glTF Validator on one file: prints its issue counts, errors and warnings; exits 1
// when it reports an error. Installed by scripts/setup.sh into .tools/gltf-validator.
//
//   node scripts/gltf_validate.mjs FILE.glb|FILE.gltf
import { readFileSync } from "node:fs";
import { createRequire } from "node:module";
import { dirname, join } from "node:path";
import { fileURLToPath } from "node:url";

const root = join(dirname(fileURLToPath(import.meta.url)), "..");
const require = createRequire(join(root, ".tools/gltf-validator/package.json"));
const validator = require("gltf-validator");
const file = process.argv[2];
const report = await validator.validateBytes(new Uint8Array(readFileSync(file)), {
  maxIssues: 0,
  // lpnn's files embed every resource; an external one is an error in itself.
  externalResourceFunction: (uri) => Promise.reject(new Error(`external resource ${uri}`)),
});
const i = report.issues;
console.log(
  JSON.stringify({
    validator: report.validatorVersion,
    errors: i.numErrors,
    warnings: i.numWarnings,
    infos: i.numInfos,
    hints: i.numHints,
    messages: i.messages.filter((m) => m.severity <= 1).map((m) => `${m.code} ${m.pointer ?? ""}: ${m.message}`),
  }),
);
process.exit(i.numErrors > 0 ? 1 : 0);
