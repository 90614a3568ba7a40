// Validates glTF/GLB files with the Khronos glTF-Validator; prints one JSON report per file.
// Usage: node tools/validate_gltf.mjs FILE...   (exit 1 if any file has errors or warnings)
import { readFile } from "node:fs/promises";
import { basename } from "node:path";
import validator from "gltf-validator";

let bad = false;
for (const file of process.argv.slice(2)) {
  const data = new Uint8Array(await readFile(file));
  const report = await validator.validateBytes(data, {
    uri: basename(file),
    maxIssues: 100,
    // External resources are never fetched: a reference to one is reported as an issue.
    externalResourceFunction: (uri) => Promise.reject(new Error(`external resource not allowed: ${uri}`)),
  });
  const { numErrors, numWarnings, numInfos, numHints } = report.issues;
  if (numErrors || numWarnings) bad = true;
  console.log(JSON.stringify({ file, numErrors, numWarnings, numInfos, numHints, messages: report.issues.messages }));
}
process.exit(bad ? 1 : 0);
