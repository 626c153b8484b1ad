# run-reader.sh SCENE: SCENE for WALL s with --view and reader.py attached
# from the start (no browser).
B=${BLAZE:-blaze}; out=$(mktemp -d); W=${WALL:-95}
$B run "$1" --out $out/o --wall-limit $W --view --port 8182 2> $out/err & run=$!
until grep -q "^view:" $out/err 2>/dev/null; do sleep 0.1; done
python3 reader.py 8182 $((W - 5)) > $out/reader & wait $run; wait
grep -E "^step|^done" $out/err; echo "reader: $(cat $out/reader) over $((W - 5)) s"
