#!/usr/bin/env python3
"""Prints the engine's module import graph (top-level modules of crates/mote_engine/src) and
any import circle. Exit status 1 when there is a circle. `crate::X` paths in doc comments and
tests are ignored; `lib.rs` (the re-exports) is the top; `crate::Name` is resolved through its
re-exports to the module that defines `Name`."""
import os, re, sys

SRC = os.path.join(os.path.dirname(__file__), '..', 'crates', 'mote_engine', 'src')
TOP = {'lib'}

def module_of(path):
    rel = os.path.relpath(path, SRC)
    return rel.split(os.sep)[0].removesuffix('.rs')

def code_lines(text):
    """The file's code without comments and test-only items: an inline `#[cfg(test)] mod x {`
    ends the code (test modules come last); a `#[cfg(test)]` item of one line (`mod x;`,
    `use ...;`) is dropped alone."""
    out, pending = [], False
    for line in text.split('\n'):
        s = line.strip()
        if s.startswith('//'):
            continue
        if s.startswith('#[cfg(test)]'):
            pending = True
            continue
        if pending:
            if s.startswith('#['):
                continue
            pending = False
            if re.match(r'(pub(\([a-z]+\))? )?mod [a-z_0-9]+\s*\{', s):
                break
            if s.endswith(';'):
                continue
        out.append(line.split('//')[0])
    return '\n'.join(out)

def test_only_files(src):
    """Files of modules declared `#[cfg(test)] mod x;`."""
    skip = set()
    for root, _, files in os.walk(src):
        for f in files:
            if not f.endswith('.rs'):
                continue
            lines = open(os.path.join(root, f)).read().split('\n')
            for a, b in zip(lines, lines[1:]):
                m = re.match(r'\s*(?:pub(?:\([a-z]+\))? )?mod ([a-z_0-9]+);', b)
                if a.strip().startswith('#[cfg(test)]') and m:
                    base = root if f in ('mod.rs', 'lib.rs') else os.path.join(root, f[:-3])
                    skip.add(os.path.normpath(os.path.join(base, m.group(1) + '.rs')))
                    skip.add(os.path.normpath(os.path.join(base, m.group(1), 'mod.rs')))
    return skip

# `crate::Name` through the root's re-exports: `pub use module::{Name, ...}` in lib.rs.
reexports = {}
lib = code_lines(open(os.path.join(SRC, 'lib.rs')).read())
for module, names in re.findall(r'pub use ([a-z_]+)(?:::[a-z_]+)*::\{([^}]*)\}', lib, re.S):
    for name in re.findall(r'[A-Za-z_][A-Za-z0-9_]*', names):
        reexports[name] = module
for module, name in re.findall(r'pub use ([a-z_]+)(?:::[a-z_]+)*::([A-Za-z_][A-Za-z0-9_]*);', lib):
    reexports[name] = module

edges = {}
TEST_ONLY = test_only_files(SRC)
for root, _, files in os.walk(SRC):
    for f in files:
        if not f.endswith('.rs'):
            continue
        p = os.path.join(root, f)
        if os.path.normpath(p) in TEST_ONLY:
            continue
        m = module_of(p)
        text = code_lines(open(p).read())
        for target in re.findall(r'crate::([a-z_]+)', text):
            if target != m:
                edges.setdefault(m, set()).add(target)
        for name in re.findall(r'crate::([A-Z][A-Za-z0-9_]*)', text):
            target = reexports.get(name)
            if target and target != m:
                edges.setdefault(m, set()).add(target)
        # `use crate::{a, b::...}` groups
        for group in re.findall(r'use crate::\{([^}]*)\}', text, re.S):
            for target in re.findall(r'(?:^|,)\s*([a-z_]+)', group):
                if target != m:
                    edges.setdefault(m, set()).add(target)

mods = sorted(set(edges) | {t for ts in edges.values() for t in ts})
for m in mods:
    print(f"{m:12} -> {', '.join(sorted(edges.get(m, ())))}")

# Strongly connected components (Tarjan), ignoring the top modules.
index, low, stack, on, sccs, counter = {}, {}, [], set(), [], [0]
def visit(v):
    index[v] = low[v] = counter[0]; counter[0] += 1
    stack.append(v); on.add(v)
    for w in edges.get(v, ()):
        if w in TOP:
            continue
        if w not in index:
            visit(w); low[v] = min(low[v], low[w])
        elif w in on:
            low[v] = min(low[v], index[w])
    if low[v] == index[v]:
        comp = []
        while True:
            w = stack.pop(); on.discard(w); comp.append(w)
            if w == v:
                break
        if len(comp) > 1:
            sccs.append(sorted(comp))
sys.setrecursionlimit(10000)
for m in mods:
    if m not in index and m not in TOP:
        visit(m)
if sccs:
    for c in sccs:
        print('circle:', ' <-> '.join(c))
    sys.exit(1)
print('no import circle')
