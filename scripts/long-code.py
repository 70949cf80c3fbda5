#!/usr/bin/env python3
"""The workspace's non-test .rs files over 600 lines (before their test module) and functions
over 120 lines, the limits of docs/architecture.md. Run from the checkout: scripts/long-code.py"""
import re, subprocess, sys
def code_lines(lines):
    """Each line with its strings, chars and comments blanked, a string read across lines (a
    message continued with a trailing backslash), raw strings and block comments too."""
    out, state = [], None  # None, 'str', 'block' or ('raw', hashes)
    for l in lines:
        c, i = [], 0
        while i < len(l):
            ch = l[i]
            if state == 'str':
                if ch == '\\': i += 2; continue
                if ch == '"': state = None
                i += 1; continue
            if state == 'block':
                k = l.find('*/', i)
                if k < 0: break
                i, state = k + 2, None; continue
            if isinstance(state, tuple):
                close = '"' + '#' * state[1]
                k = l.find(close, i)
                if k < 0: break
                i, state = k + len(close), None; continue
            if l.startswith('//', i): break
            if l.startswith('/*', i): state = 'block'; i += 2; continue
            m = re.match(r'b?r(#*)"', l[i:])
            if m and (i == 0 or not (l[i-1].isalnum() or l[i-1] == '_')):
                state = ('raw', len(m.group(1))); c.append('""'); i += m.end(); continue
            if ch == '"': state = 'str'; c.append('""'); i += 1; continue
            m = re.match(r"'(\\.[^']*|[^'\\])'", l[i:])
            if m: c.append("''"); i += m.end(); continue
            c.append(ch); i += 1
        out.append(''.join(c))
    return out
files = subprocess.check_output(['git','ls-files','*.rs'], text=True).split()
files = [f for f in files if not re.search(r'(^|/)(tests|benches|fuzz)/', f) and not f.endswith('/tests.rs')]
long_files, long_fns = [], []
fn_re = re.compile(r'^\s*(pub(\([^)]*\))?\s+)?(const\s+)?(async\s+)?(unsafe\s+)?(extern\s+"C"\s+)?fn\s+(\w+)')
for f in files:
    lines = open(f, encoding='utf-8').read().split('\n')
    end = len(lines)
    for i, l in enumerate(lines):
        if l.strip() == '#[cfg(test)]' and i + 1 < len(lines) and re.match(r'\s*mod \w+', lines[i+1]):
            end = i; break
    body = lines[:end]
    while body and body[-1].strip() == '': body.pop()
    if len(body) > 600: long_files.append((len(body), f))
    code = code_lines(body)
    i = 0
    while i < len(body):
        m = fn_re.match(body[i])
        if m:
            depth, started, j = 0, False, i
            while j < len(body):
                s = code[j]
                if not started and ';' in s and '{' not in s: break
                depth += s.count('{') - s.count('}')
                if '{' in s: started = True
                if started and depth <= 0: break
                j += 1
            n = j - i + 1
            if started and n > 120: long_fns.append((n, f, i + 1, m.group(7)))
            i += 1
        else: i += 1
print(f'files over 600 lines before tests: {len(long_files)}')
for n, f in sorted(long_files, reverse=True): print(f'  {n:5d} {f}')
print(f'functions over 120 lines: {len(long_fns)}')
for n, f, l, name in sorted(long_fns, reverse=True): print(f'  {n:5d} {f}:{l} {name}')
