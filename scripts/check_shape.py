#!/usr/bin/python3
"""The code's shape, measured (docs/development.md, "Shape"): what a reviewer checks by hand,
said with numbers so that it can fail.

- folders: the C++ lines of each top-level folder; the biggest at most 25% of all;
- layers: no file includes one of a higher room (dsp < mocap, proto < stream < learn, bridge <
  node < room < tools < bench, tests), nor one of a room beside its own (learn and bridge);
- cycles: no two modules (a .hpp and its .cpp) of a folder include each other, directly or
  around a circle;
- functions: none over 80 lines outside tests/ and vendored code;
- fixed waits: a sleep in a test that is no step of a loop waiting for something has a comment
  on its line saying why it cannot wait for an event; at most 8 of them.

usage: /usr/bin/python3 scripts/check_shape.py [--list]   (exit 1 if a rule is broken)
"""
import os
import re
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
LAYER = {"dsp": 0, "mocap": 1, "proto": 1, "stream": 2, "learn": 3, "bridge": 3, "node": 4,
         "room": 5, "tools": 6, "bench": 7, "tests": 7}
MAX_FUNCTION_LINES = 80
MAX_FIXED_WAITS = 8


def sources():
    for folder in LAYER:
        for dirpath, _, names in os.walk(os.path.join(ROOT, folder)):
            if "vendor" in dirpath or "node_modules" in dirpath:
                continue
            for n in names:
                if n.endswith((".cpp", ".hpp", ".h")):
                    yield os.path.relpath(os.path.join(dirpath, n), ROOT)


def strip(text):
    """The code without comments, strings and character literals (their lines kept)."""
    out, i, n = [], 0, len(text)
    while i < n:
        c = text[i]
        if text.startswith("//", i):
            j = text.find("\n", i)
            i = n if j < 0 else j
        elif text.startswith("/*", i):
            j = text.find("*/", i + 2)
            j = n if j < 0 else j + 2
            out.append("\n" * text.count("\n", i, j))
            i = j
        elif text.startswith('R"', i) and (i == 0 or not (text[i - 1].isalnum() or text[i - 1] == "_")):
            d = text[i + 2:text.find("(", i)]
            j = text.find(")" + d + '"', i)
            j = n if j < 0 else j + len(d) + 2
            out.append('""' + "\n" * text.count("\n", i, j))
            i = j
        elif c in "\"'":
            j = i + 1
            while j < n and text[j] != c:
                j += 2 if text[j] == "\\" else 1
            out.append(c + c)
            i = j + 1
        else:
            out.append(c)
            i += 1
    return "".join(out)


def functions(path):
    """(name, first line, lines) of each function body in the file: a `{` after a `)` (with
    const, noexcept, override, a trailing return type or a constructor's initialisers between)
    met outside any function."""
    code = strip(open(os.path.join(ROOT, path), errors="replace").read())
    out, depth, inside = [], 0, None
    # where each '{' is: an opening of a function body or not
    for m in re.finditer(r"[{}]", code):
        if m.group() == "{":
            if inside is None:
                head = code[max(0, m.start() - 400):m.start()]
                head = head[max(head.rfind(";"), head.rfind("}"), head.rfind("{")) + 1:]
                flat = " ".join(head.split())
                is_fn = bool(re.search(r"\)\s*(const|noexcept|override|final|mutable|->[^{]*|:[^{]*|\s)*$", flat)) \
                    and not re.match(r"^(namespace|class|struct|enum|union|extern)\b", flat) \
                    and not re.search(r"\b(if|for|while|switch|catch)\s*\(", flat) \
                    and not re.search(r"=\s*[\[{(]", flat.split(")")[0] if ")" in flat else flat)
                if is_fn:
                    name = re.findall(r"([~\w:]+)\s*\(", flat)
                    inside = (name[0] if name else "?", code.count("\n", 0, m.start()) + 1, depth)
            depth += 1
        else:
            depth -= 1
            if inside is not None and depth == inside[2]:
                end = code.count("\n", 0, m.start()) + 1
                out.append((inside[0], inside[1], end - inside[1] + 1))
                inside = None
    return out


def includes(path):
    text = open(os.path.join(ROOT, path), errors="replace").read()
    return re.findall(r'^\s*#include\s+"([^"]+)"', text, re.M)


def resolve(path, inc):
    """An include's file relative to the root: its own folder first, then the root."""
    here = os.path.normpath(os.path.join(os.path.dirname(path), inc))
    if os.path.exists(os.path.join(ROOT, here)):
        return here
    if os.path.exists(os.path.join(ROOT, inc)):
        return os.path.normpath(inc)
    return None


def fixed_waits():
    """Sleeps in tests that are no step of a loop, by file: (line number, text)."""
    out = []
    for dirpath, _, names in os.walk(os.path.join(ROOT, "tests")):
        if "node_modules" in dirpath:
            continue
        for n in names:
            if not n.endswith((".py", ".cpp", ".js")) or n.endswith("_sim.py"):
                continue
            path = os.path.join(dirpath, n)
            lines = open(path, errors="replace").read().split("\n")
            for k, line in enumerate(lines):
                if not re.search(r"\btime\.sleep\(|sleep_for\(|await sleep\(", line):
                    continue
                if re.match(r"\s*(def|function|const sleep)\b", line):
                    continue
                indent = len(line) - len(line.lstrip())
                in_loop = False
                for back in range(k - 1, max(-1, k - 40), -1):
                    b = lines[back]
                    if not b.strip():
                        continue
                    bi = len(b) - len(b.lstrip())
                    if bi < indent:
                        if re.match(r"\s*(while|for)\b", b):
                            in_loop = True
                            break
                        if re.match(r"\s*(if|else|elif|try|with|except|finally)\b", b) or b.rstrip().endswith("{"):
                            indent = bi
                            if re.match(r"\s*(while|for)\b", b):
                                in_loop = True
                                break
                            continue
                        break
                if not in_loop:
                    out.append((os.path.relpath(path, ROOT), k + 1, line.strip()))
    return out


def main():
    listing = "--list" in sys.argv
    broken = []
    files = sorted(sources())
    lines = {}
    for f in files:
        lines.setdefault(f.split("/")[0], 0)
        lines[f.split("/")[0]] += open(os.path.join(ROOT, f), errors="replace").read().count("\n")
    total = sum(lines.values())
    biggest = max(lines, key=lines.get)
    print("C++ lines by folder: " + ", ".join(f"{k} {v}" for k, v in sorted(lines.items(), key=lambda x: -x[1]))
          + f"; {total} in all; the biggest, {biggest}, {100 * lines[biggest] / total:.1f}%")
    if lines[biggest] > 0.25 * total:
        broken.append(f"{biggest} holds more than 25% of the C++ lines")

    graph = {}
    for f in files:
        room = f.split("/")[0]
        for inc in includes(f):
            target = resolve(f, inc)
            if target is None:
                continue
            troom = target.split("/")[0]
            if troom not in LAYER:
                continue
            if troom != room and (LAYER[troom] > LAYER[room] or
                                  (LAYER[troom] == LAYER[room] and room not in ("tests", "bench"))):
                broken.append(f"{f} includes {target}: a room above or beside its own")
            if troom == room:
                mod = lambda p: os.path.splitext(p)[0]  # noqa: E731
                if mod(f) != mod(target):
                    graph.setdefault(mod(f), set()).add(mod(target))
    # cycles among modules
    state = {}

    def visit(m, stack):
        state[m] = 1
        stack.append(m)
        for t in graph.get(m, ()):
            if state.get(t) == 1:
                broken.append("an include circle: " + " -> ".join(stack[stack.index(t):] + [t]))
            elif not state.get(t):
                visit(t, stack)
        stack.pop()
        state[m] = 2
    for m in sorted(graph):
        if not state.get(m):
            visit(m, [])

    long_ones = []
    for f in files:
        if f.startswith("tests/"):
            continue
        for name, first, n in functions(f):
            if n > MAX_FUNCTION_LINES:
                long_ones.append((n, f, first, name))
    for n, f, first, name in sorted(long_ones, reverse=True):
        broken.append(f"{f}:{first}: {name} is {n} lines (at most {MAX_FUNCTION_LINES})")

    waits = fixed_waits()
    bare = [w for w in waits if "#" not in w[2] and "//" not in w[2]]
    print(f"fixed waits in tests: {len(waits)} ({len(bare)} without a comment saying why)")
    if listing:
        for w in waits:
            print(f"  {w[0]}:{w[1]}: {w[2]}")
    for w in bare:
        broken.append(f"{w[0]}:{w[1]}: a fixed wait without a comment saying why: {w[2]}")
    if len(waits) > MAX_FIXED_WAITS:
        broken.append(f"{len(waits)} fixed waits in tests (at most {MAX_FIXED_WAITS})")

    for b in broken:
        print("shape: " + b)
    print("shape: " + ("ok" if not broken else f"{len(broken)} rule(s) broken"))
    return 1 if broken else 0


if __name__ == "__main__":
    sys.exit(main())
