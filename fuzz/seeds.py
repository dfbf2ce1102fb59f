#!/usr/bin/env python3
"""Writes the seed corpora of the fuzz targets into fuzz/corpus/<target>/ (run from anywhere):

- scene: scenes/*.ron, and the hostile scenes of tests/hostile_scenes.rs (each case's edits
  applied to its shipped scene);
- urdf: robots/*.urdf, tests/fixtures/*.urdf, and the hostile URDFs of tests/hostile_urdfs.rs;
- sweep: sweeps/*.ron, docs/cluster/small_push_campaign.ron, the sweep.json of a real campaign
  (fuzz/fixtures/campaign) and a few hostile edits of it;
- controller, ecs: a few fixed pseudo-random byte strings (their input is `arbitrary` data).

The hostile cases are read out of the test files by evaluating the small subset of Rust their
`cases()` use (string literals, constants, `edit`, `replace`, `replacen`, `repeat`, `format!`,
`nested`, `many_dof`); a case this script cannot evaluate is skipped and counted. Files over
200 KiB are left out, and every corpus holds at most 300 files.
"""

import json
import random
import re
import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CORPUS = ROOT / "fuzz" / "corpus"
MAX_BYTES = 200 * 1024
MAX_FILES = 300


class Unsupported(Exception):
    pass


class Parser:
    """A tiny evaluator for the Rust expressions of the hostile test cases."""

    def __init__(self, src, env):
        self.s = src
        self.i = 0
        self.env = env

    def ws(self):
        while self.i < len(self.s):
            if self.s[self.i].isspace():
                self.i += 1
            elif self.s.startswith("//", self.i):
                self.i = self.s.index("\n", self.i)
            else:
                break

    def peek(self, t):
        self.ws()
        return self.s.startswith(t, self.i)

    def eat(self, t):
        if not self.peek(t):
            raise Unsupported(f"expected {t!r} at {self.s[self.i:self.i + 40]!r}")
        self.i += len(t)

    def string(self):
        self.ws()
        s = self.s
        m = re.match(r'r(#*)"', s[self.i:])
        if m:
            close = '"' + m.group(1)
            start = self.i + len(m.group(0))
            end = s.index(close, start)
            self.i = end + len(close)
            return s[start:end]
        if s[self.i] != '"':
            return None
        self.i += 1
        out = []
        while s[self.i] != '"':
            c = s[self.i]
            if c == "\\":
                n = s[self.i + 1]
                self.i += 2
                if n == "n":
                    out.append("\n")
                elif n == "t":
                    out.append("\t")
                elif n == "r":
                    out.append("\r")
                elif n == "0":
                    out.append("\0")
                elif n in "\\\"'":
                    out.append(n)
                elif n == "u":
                    end = s.index("}", self.i)
                    out.append(chr(int(s[self.i + 1:end], 16)))
                    self.i = end + 1
                elif n == "x":
                    out.append(chr(int(s[self.i:self.i + 2], 16)))
                    self.i += 2
                elif n == "\n":
                    while s[self.i].isspace():
                        self.i += 1
                else:
                    raise Unsupported("escape")
            else:
                out.append(c)
                self.i += 1
        self.i += 1
        return "".join(out)

    def number(self):
        self.ws()
        m = re.match(r"[0-9][0-9_]*", self.s[self.i:])
        if not m:
            return None
        self.i += len(m.group(0))
        return int(m.group(0).replace("_", ""))

    def ident(self):
        self.ws()
        m = re.match(r"[A-Za-z_][A-Za-z0-9_]*(::[A-Za-z_][A-Za-z0-9_]*)*!?", self.s[self.i:])
        if not m:
            return None
        self.i += len(m.group(0))
        return m.group(0)

    def args(self):
        self.eat("(")
        out = []
        while not self.peek(")"):
            out.append(self.expr())
            if self.peek(","):
                self.eat(",")
        self.eat(")")
        return out

    def primary(self):
        if self.peek("&"):
            self.eat("&")
        v = self.string()
        if v is not None:
            return v
        v = self.number()
        if v is not None:
            return v
        name = self.ident()
        if name is None:
            raise Unsupported(f"at {self.s[self.i:self.i + 40]!r}")
        if name == "format!":
            a = self.args()
            return rust_format(a[0], a[1:], self.env)
        if self.peek("("):
            a = self.args()
            return call(name, a, self.env)
        if name in self.env:
            return self.env[name]
        raise Unsupported(name)

    def expr(self):
        v = self.primary()
        while self.peek("."):
            self.eat(".")
            m = self.ident()
            a = self.args()
            v = method(v, m, a)
        if self.peek("<<"):
            raise Unsupported("shift")
        return v


def rust_format(fmt, args, env):
    out, k, i = [], 0, 0
    while i < len(fmt):
        if fmt.startswith("{{", i):
            out.append("{")
            i += 2
        elif fmt.startswith("}}", i):
            out.append("}")
            i += 2
        elif fmt[i] == "{":
            j = fmt.index("}", i)
            name = fmt[i + 1:j]
            if name == "":
                out.append(str(args[k]))
                k += 1
            elif name in env:
                out.append(str(env[name]))
            else:
                raise Unsupported("format " + name)
            i = j + 1
        else:
            out.append(fmt[i])
            i += 1
    return "".join(out)


def method(v, m, a):
    if m == "into" or m == "to_string":
        return v
    if m == "replace":
        return v.replace(a[0], a[1])
    if m == "replacen":
        return v.replace(a[0], a[1], a[2])
    if m == "repeat":
        return v * a[0]
    raise Unsupported("method " + m)


def nested(depth):
    return '<robot name="deep"><link name="a">' + "<x>" * depth + "</x>" * depth + "</link></robot>"


def many_dof(n):
    u = '<robot name="long"><link name="l0"/>'
    for i in range(1, n + 1):
        u += (
            f'<joint name="j{i}" type="revolute"><parent link="l{i - 1}"/><child link="l{i}"/><origin xyz="0.1 0 0"/>'
            f'<axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint><link name="l{i}"><inertial>'
            f'<mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>'
        )
    return u + "</robot>"


def call(name, a, env):
    if name == "edit":
        base = env["base_urdf"]
        if a[0] not in base:
            raise Unsupported("edit of text not in the base URDF")
        return base.replace(a[0], a[1], 1)
    if name == "base_urdf":
        return env["base_urdf"]
    if name == "String::new":
        return ""
    if name == "nested":
        return nested(a[0])
    if name == "many_dof":
        return many_dof(a[0])
    if name == "Some":
        return a[0]
    raise Unsupported("call " + name)


def rust_consts(src, env):
    for m in re.finditer(r'const ([A-Z0-9_]+): &str = ', src):
        p = Parser(src, env)
        p.i = m.end()
        try:
            env[m.group(1)] = p.expr()
        except Unsupported:
            pass


def lets(body, env):
    for m in re.finditer(r"let ([a-z_]+)(: [A-Za-z]+)? = ", body):
        p = Parser(body, env)
        p.i = m.end()
        try:
            env[m.group(1)] = p.expr()
        except (Unsupported, ValueError, IndexError):
            pass


def cases_body(src):
    start = src.index("fn cases()")
    return src[start:src.index("\n}\n", start)]


def hostile_scenes():
    src = (ROOT / "tests/hostile_scenes.rs").read_text()
    env = {"None": None}
    rust_consts(src, env)
    body = cases_body(src)
    lets(body, env)
    out, skipped = {}, 0
    for m in re.finditer(r"\bcase\(", body):
        p = Parser(body, env)
        p.i = m.end() - 1
        try:
            a = p.args()
            edits = [(a[2], a[3])]
            while p.peek(".and("):
                p.eat(".and")
                b = p.args()
                edits.append((b[0], b[1]))
            text = (ROOT / "scenes" / a[1]).read_text()
            for f, t in edits:
                if f not in text:
                    raise Unsupported("edit of text not in the scene")
                text = text.replace(f, t, 1)
            out["hostile-" + a[0] + ".ron"] = text
        except (Unsupported, ValueError, IndexError):
            skipped += 1
    return out, skipped


def hostile_urdfs():
    src = (ROOT / "tests/hostile_urdfs.rs").read_text()
    env = {"None": None, "base_urdf": (ROOT / "robots/planar_4r.urdf").read_text()}
    rust_consts(src, env)
    body = cases_body(src)
    lets(body, env)
    out, skipped = {}, 0
    for m in re.finditer(r'\bc\(\s*"|urdf: Some\(', body):
        p = Parser(body, env)
        try:
            if m.group(0).startswith("urdf"):
                p.i = m.end() - 1
                value = p.args()[0]
                case_id = re.findall(r'id: "([^"]+)"', body[:m.start()])[-1]
            else:
                p.i = m.start() + 1
                a = p.args()
                case_id, value = a[0], a[1]
            out["hostile-" + case_id + ".urdf"] = value
        except (Unsupported, ValueError, IndexError):
            skipped += 1
    return out, skipped


def sweep_json_variants():
    base = json.loads((ROOT / "fuzz/fixtures/campaign/sweep.json").read_text())
    out = {"campaign-sweep.json": json.dumps(base, indent=2)}
    edits = {
        "name-dotdot": ("name", ".."),
        "name-slash": ("name", "a/b"),
        "name-long": ("name", "n" * 70),
        "id-empty": ("id", ""),
        "id-path": ("id", "../x"),
        "cases-zero": ("cases", 0),
        "cases-many": ("cases", 1000),
        "cases-huge": ("cases", 10**12),
        "cases-negative": ("cases", -1),
        "columns-bad": ("columns", ["a,b", "x"]),
        "columns-missing": ("columns", ["push_seed"]),
        "columns-newline": ("columns", ["push\nseed", "kappa"]),
        "sweep-abs": ("sweep", "/etc/passwd"),
        "sweep-escape": ("sweep", "a\u001b[2Jb"),
    }
    for k, (f, v) in edits.items():
        d = dict(base)
        d[f] = v
        out[f"campaign-{k}.json"] = json.dumps(d)
    d = dict(base)
    d["extra"] = 1
    out["campaign-unknown-field.json"] = json.dumps(d)
    out["campaign-truncated.json"] = json.dumps(base)[:40]
    out["campaign-array.json"] = "{}"
    return out


def write(target, files):
    d = CORPUS / target
    if d.exists():
        shutil.rmtree(d)
    d.mkdir(parents=True)
    kept = 0
    for name, data in sorted(files.items()):
        if isinstance(data, str):
            data = data.encode("utf-8")
        if len(data) > MAX_BYTES or kept >= MAX_FILES:
            continue
        (d / re.sub(r"[^A-Za-z0-9_.-]", "_", name)).write_bytes(data)
        kept += 1
    print(f"{target}: {kept} seeds")


def main():
    scenes = {p.name: p.read_text() for p in sorted((ROOT / "scenes").glob("*.ron"))}
    hs, skipped = hostile_scenes()
    scenes.update(hs)
    print(f"hostile scenes: {len(hs)} extracted, {skipped} skipped", file=sys.stderr)
    write("scene", scenes)

    urdfs = {p.name: p.read_text() for p in sorted((ROOT / "robots").glob("*.urdf"))}
    urdfs.update({"fixture-" + p.name: p.read_text() for p in sorted((ROOT / "tests/fixtures").glob("*.urdf"))})
    hu, skipped = hostile_urdfs()
    urdfs.update(hu)
    print(f"hostile URDFs: {len(hu)} extracted, {skipped} skipped", file=sys.stderr)
    write("urdf", urdfs)

    sweeps = {p.name: p.read_text() for p in sorted((ROOT / "sweeps").glob("*.ron"))}
    sweeps["small_push_campaign.ron"] = (ROOT / "docs/cluster/small_push_campaign.ron").read_text()
    sweeps.update(sweep_json_variants())
    write("sweep", sweeps)

    rng = random.Random(16)
    for target in ["controller", "ecs"]:
        write(target, {f"random-{k:02}": bytes(rng.randrange(256) for _ in range(64 << (k % 5))) for k in range(16)})


if __name__ == "__main__":
    main()
