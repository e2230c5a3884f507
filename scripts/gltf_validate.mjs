// The Khronos glTF Validator on each file named: prints one JSON line per file (its issue
// counts, errors and warnings) and exits 1 when any file has an error. Installed by
// scripts/setup.sh into .tools/gltf-validator.
//
//   node scripts/gltf_validate.mjs FILE.glb|FILE.gltf [FILE ...]
import { readFileSync } from "node:fs";
import { createRequire } from "node:module";
import { dirname, join } from "node:path";
import { fileURLToPath } from "node:url";

const root = join(dirname(fileURLToPath(import.meta.url)), "..");
const require = createRequire(join(root, ".tools/gltf-validator/package.json"));
const validator = require("gltf-validator");
let failed = false;
for (const file of process.argv.slice(2)) {
  const report = await validator.validateBytes(new Uint8Array(readFileSync(file)), {
    maxIssues: 0,
    // lpnn's files embed every resource; an external one is an error in itself.
    externalResourceFunction: (uri) => Promise.reject(new Error(`external resource ${uri}`)),
  });
  const i = report.issues;
  failed ||= i.numErrors > 0;
  console.log(
    JSON.stringify({
      file,
      validator: report.validatorVersion,
      errors: i.numErrors,
      warnings: i.numWarnings,
      infos: i.numInfos,
      hints: i.numHints,
      messages: i.messages
        .filter((m) => m.severity <= 1)
        .map((m) => `${m.code} ${m.pointer ?? ""}: ${m.message}`),
    }),
  );
}
process.exit(failed ? 1 : 0);
