// Run Python under the MicroPython WebAssembly port (32-bit small ints, ticks wrapping at 2**30).
//   node tests/wasm/run.mjs [--file HOST_PATH:PORT_PATH]... SCRIPT.py [ARGS...]
// The repository's shared/ and tests/ are copied into the port's file system at /repo, which
// is put on sys.path; SCRIPT runs as __main__ with sys.argv = [SCRIPT, ...ARGS].
// Exit status: 0, or 1 when the script raised (SystemExit codes are passed through).
import { loadMicroPython } from "@micropython/micropython-webassembly-pyscript";
import fs from "node:fs";
import path from "node:path";
import { fileURLToPath } from "node:url";

const repo = path.resolve(path.dirname(fileURLToPath(import.meta.url)), "..", "..");
const args = process.argv.slice(2);
const extra = [];
while (args[0] === "--file") {
  args.shift();
  const [host, port] = args.shift().split(":");
  extra.push([host, port]);
}
if (args.length < 1) {
  console.error("usage: node tests/wasm/run.mjs [--file HOST:PORT]... SCRIPT.py [ARGS...]");
  process.exit(2);
}

const SENTINEL = "@@wasm-exit-status:";
process.exitCode = 1; // until the script reports its own status
const mp = await loadMicroPython({
  heapsize: 8 * 1024 * 1024,
  stdout: (line) => {
    if (line.startsWith(SENTINEL)) process.exitCode = Number(line.slice(SENTINEL.length));
    else process.stdout.write(line + "\n");
  },
  stderr: (line) => process.stderr.write(line + "\n"),
});

function mkdirs(p) {
  let cur = "";
  for (const part of p.split("/").filter(Boolean)) {
    cur += "/" + part;
    try { mp.FS.mkdir(cur); } catch (e) { /* exists */ }
  }
}

function copyTree(hostDir, portDir) {
  mkdirs(portDir);
  for (const ent of fs.readdirSync(hostDir, { withFileTypes: true })) {
    if (ent.name === "__pycache__" || ent.name.startsWith(".")) continue;
    const h = path.join(hostDir, ent.name);
    const p = portDir + "/" + ent.name;
    if (ent.isDirectory()) copyTree(h, p);
    else if (ent.name.endsWith(".py")) mp.FS.writeFile(p, fs.readFileSync(h));
  }
}

copyTree(path.join(repo, "shared"), "/repo/shared");
copyTree(path.join(repo, "firmware"), "/repo/firmware");
copyTree(path.join(repo, "tests", "core"), "/repo/tests/core");
mp.FS.writeFile("/repo/tests/__init__.py", "");
for (const [host, port] of extra) {
  mkdirs(path.posix.dirname(port));
  mp.FS.writeFile(port, fs.readFileSync(host));
}
const script = args[0];
const scriptPort = "/repo/__main_script__.py";
mp.FS.writeFile(scriptPort, fs.readFileSync(script));

const argv = JSON.stringify([script, ...args.slice(1)]);
const code = `
import sys
sys.path.insert(0, "/repo")
sys.argv[:] = ${argv}
_status = 0
try:
    exec(open("${scriptPort}").read(), {"__name__": "__main__"})
except SystemExit as e:
    _status = e.args[0] if e.args else 0
    if not isinstance(_status, int):
        print(_status)
        _status = 1
except Exception as e:
    sys.print_exception(e)
    _status = 1
print("${SENTINEL}%d" % _status)
`;
try {
  mp.runPython(code);
} catch (e) {
  console.error(String(e));
  process.exitCode = 1;
}
