#!/usr/bin/env python3
"""Lists the file circles inside each crate: files that import, through a chain of `use`s and
`crate::`/`super::` paths, a file that imports them back (ARCHITECTURE.md, "Inside a crate").

A module's own children are its tree, not an import: `mod.rs` naming `child::X` is no edge, a
child naming `super::X` is one. Names re-exported by `lib.rs` (`use crate::{Env, SimError}`)
count as imports of the file that defines them.

    scripts/file-circles.py [CRATES_DIR]    exit 1 when a circle exists, listing each
    scripts/file-circles.py --self-test     checks the checker on a made-up crate
"""
import os
import re
import sys

SELF_TEST = sys.argv[1:] == ["--self-test"]
root = sys.argv[1] if len(sys.argv) > 1 and not SELF_TEST else os.path.join(os.path.dirname(__file__), "..", "crates")


def module_files(src):
    """Module path (tuple) -> file, for every .rs file under src."""
    modules = {}
    for d, _, names in os.walk(src):
        for n in names:
            if not n.endswith(".rs"):
                continue
            rel = os.path.relpath(os.path.join(d, n), src)[:-3].split(os.sep)
            if rel[-1] in ("lib", "main", "mod"):
                rel = rel[:-1]
            if rel and rel[0] == "bin":
                continue
            modules[tuple(rel)] = os.path.join(d, n)
    return modules


RAW_STRING = re.compile(r'b?r(#*)"')
CHAR = re.compile(r"'(?:\\.[^']*|[^\\'])'")


def strip_comments(text):
    """The code of a Rust file without its comments and with every string literal emptied, in one
    left-to-right scan (a `//` inside a string such as "ws://…" starts no comment, a quote
    inside a comment or a char literal starts no string)."""
    out, i, n = [], 0, len(text)
    while i < n:
        c = text[i]
        if text.startswith("//", i):
            i = text.find("\n", i)
            i = n if i < 0 else i
        elif text.startswith("/*", i):
            depth, i = 1, i + 2
            while i < n and depth:
                if text.startswith("/*", i):
                    depth, i = depth + 1, i + 2
                elif text.startswith("*/", i):
                    depth, i = depth - 1, i + 2
                else:
                    i += 1
            out.append(" ")
        elif (m := RAW_STRING.match(text, i)) and (i == 0 or not (text[i - 1].isalnum() or text[i - 1] == "_")):
            end = text.find('"' + m.group(1), m.end())
            out.append('""')
            i = n if end < 0 else end + 1 + len(m.group(1))
        elif c == '"':
            i += 1
            while i < n and text[i] != '"':
                i += 2 if text[i] == "\\" else 1
            out.append('""')
            i += 1
        elif c == "'" and (m := CHAR.match(text, i)):
            out.append("' '")
            i = m.end()
        else:
            out.append(c)
            i += 1
    return "".join(out)


def use_paths(text):
    """Every path a file names: `use` trees expanded, and inline `crate::`/`super::` paths."""
    paths = []
    for m in re.finditer(r"\buse\s+([^;]+);", text):
        paths += expand(m.group(1).replace("\n", " ").replace(" ", ""))
    for m in re.finditer(r"(?<![\w:])((?:crate|super)(?:::\w+)+)", text):
        paths.append(m.group(1).split("::"))
    return paths


def expand(tree, prefix=()):
    """`a::{b, c::{d}}` -> [[a, b], [a, c, d]]."""
    out = []
    i = tree.find("{")
    if i < 0:
        for part in split_top(tree):
            out.append(list(prefix) + [p for p in part.split("::") if p] )
        return out
    head = [p for p in tree[:i].split("::") if p]
    body = tree[i + 1 : tree.rindex("}")]
    for part in split_top(body):
        if "{" in part:
            out += expand(part, tuple(prefix) + tuple(head))
        else:
            out.append(list(prefix) + head + [p for p in part.split("::") if p])
    return out


def split_top(s):
    parts, depth, cur = [], 0, ""
    for ch in s:
        if ch == "{":
            depth += 1
        elif ch == "}":
            depth -= 1
        if ch == "," and depth == 0:
            parts.append(cur)
            cur = ""
        else:
            cur += ch
    if cur:
        parts.append(cur)
    return [p.split(" as ")[0] for p in parts if p and p != "self"]


def reexports(lib_text, modules):
    """Name -> module path of `pub use module::{Name, …}` in lib.rs."""
    names = {}
    for m in re.finditer(r"\bpub\s+use\s+([^;]+);", lib_text):
        for path in expand(m.group(1).replace("\n", " ").replace(" ", "")):
            if path and path[0] in {k[0] for k in modules if k}:
                names[path[-1]] = tuple(path[:-1])
    return names


def resolve(path, here, modules, exported):
    """The module file a path names (its longest module prefix), or None outside the crate."""
    if path[0] == "crate":
        absolute = path[1:]
    elif path[0] == "super":
        base = list(here)
        while path and path[0] == "super":
            base = base[:-1]
            path = path[1:]
        absolute = base + list(path)
    else:
        return None
    if len(absolute) == 1 and absolute[0] in exported:
        absolute = list(exported[absolute[0]]) + absolute
    for n in range(len(absolute), 0, -1):
        if tuple(absolute[:n]) in modules:
            return tuple(absolute[:n])
    return None


def circles(crate_src):
    modules = module_files(crate_src)
    lib = modules.get(())
    exported = reexports(strip_comments(open(lib).read()), modules) if lib else {}
    edges = {m: set() for m in modules}
    for m, f in modules.items():
        here = m
        for path in use_paths(strip_comments(open(f).read())):
            target = resolve(path, here, modules, exported)
            # Its own descendants are its tree; the crate root only re-exports.
            if target is None or target == m or target[: len(m)] == m or target == ():
                continue
            edges[m].add(target)
    # Strongly connected components (Tarjan).
    index, low, stack, on, comps, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in edges[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            # A child importing its ancestor is the tree, not a circle.
            if len(comp) > 1 and not all(c[: len(min(comp, key=len))] == min(comp, key=len) for c in comp):
                comps.append(sorted(comp))

    sys.setrecursionlimit(10000)
    for v in edges:
        if v not in index:
            visit(v)
    return [[os.path.relpath(modules[c], crate_src) for c in comp] for comp in comps]


def self_test():
    """A crate whose a.rs and b.rs import each other (once through a lib.rs re-export), whose
    c.rs and d.rs do so after a string with `//` and a quote char, and whose task/mod.rs and its
    child import each other (the tree: no circle)."""
    import tempfile

    files = {
        "lib.rs": "pub mod a;\npub mod b;\npub mod c;\npub mod d;\npub mod task;\npub use b::Thing;\n",
        "a.rs": "use crate::Thing; // crate::task::Nothing in a comment\npub struct A;\n",
        # Paths after a string holding `//` and after a quote char literal still count.
        "c.rs": 'pub struct C;\nconst URL: &str = "ws://x/ws"; fn g() -> crate::d::D { crate::d::D }\n',
        "d.rs": "pub struct D;\nconst Q: char = '\"'; fn h(_: crate::c::C) {}\n",
        "b.rs": "pub struct Thing;\nfn f() -> crate::a::A { crate::a::A }\n",
        "task/mod.rs": "pub mod child;\nuse child::X;\n",
        "task/child.rs": "use super::super::b::Thing;\nuse super::Y;\npub struct X;\n",
    }
    with tempfile.TemporaryDirectory() as d:
        for name, text in files.items():
            os.makedirs(os.path.dirname(os.path.join(d, name)), exist_ok=True)
            open(os.path.join(d, name), "w").write(text)
        found = circles(d)
    assert sorted(found) == [["a.rs", "b.rs"], ["c.rs", "d.rs"]], found
    print("self-test: ok (a.rs ↔ b.rs and c.rs ↔ d.rs found, task/mod.rs → task/child.rs is the tree)")


if SELF_TEST:
    self_test()
    sys.exit(0)

found = 0
for crate in sorted(os.listdir(root)):
    src = os.path.join(root, crate, "src")
    if not os.path.isdir(src):
        continue
    for comp in circles(src):
        found += 1
        print(f"{crate}: " + " ↔ ".join(comp))
print(f"{found} file circles" if found else "no file circles")
sys.exit(1 if found else 0)
