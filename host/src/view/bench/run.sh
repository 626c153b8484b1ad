# run.sh SCENE none|view: SCENE for WALL (default 95) s of wall time (BLAZE: the binary);
# with view, a headless Chromium on the page from the start. Prints the
# run's half-minute progress lines and, with view, the frames the page had
# received at 30 s and at WALL - 5 s.
B=${BLAZE:-blaze}; out=$(mktemp -d)
if [ "$2" = none ]; then
  $B run "$1" --out $out/o --wall-limit ${WALL:-95} 2>&1 | grep -E "^step|^done"; exit
fi
$B run "$1" --out $out/o --wall-limit ${WALL:-95} --view --port 8181 2> $out/err & run=$!
until grep -q "^view:" $out/err 2>/dev/null; do sleep 0.1; done
chromium --headless=new --no-sandbox --use-angle=swiftshader --enable-unsafe-swiftshader \
  --remote-debugging-port=9333 --user-data-dir=$out/profile --window-size=1000,700 \
  http://127.0.0.1:8181/ >/dev/null 2>&1 & browser=$!
sleep 30; f30=$(python3 cdp.py 9333 blazeView.framesReceived)
sleep $((${WALL:-95} - 35)); f90=$(python3 cdp.py 9333 blazeView.framesReceived)
wait $run; kill $browser; wait $browser 2>/dev/null
grep -E "^step|^done" $out/err; echo "frames received: $f30 at 30 s, $f90 at $((${WALL:-95} - 5)) s"
