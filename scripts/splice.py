"""Puts a generated Markdown file between two markers of a document, so that the document's
table has one source: `python3 scripts/splice.py NAME SOURCE.md TARGET.md` replaces what lies
between `<!-- NAME:begin ... -->` and `<!-- NAME:end -->` in TARGET.md."""
import re
import sys

name, source, target = sys.argv[1:4]
text = open(target).read()
m = re.search(r"(<!-- %s:begin[^>]*-->)(.*?)(<!-- %s:end -->)" % (name, name), text, re.S)
if not m:
    sys.exit(f"{target}: no {name} markers")
new = text[: m.start()] + m.group(1) + "\n" + open(source).read() + m.group(3) + text[m.end():]
open(target, "w").write(new)
