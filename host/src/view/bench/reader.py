# reader.py PORT SECONDS: a viewer that only reads: connects to the view's
# stream, discards what comes for SECONDS, prints the frames and bytes.
import os, socket, struct, sys, time, base64
port, secs = int(sys.argv[1]), float(sys.argv[2])
for _ in range(100):
    try:
        s = socket.create_connection(("127.0.0.1", port)); break
    except OSError:
        time.sleep(0.1)
key = base64.b64encode(os.urandom(16)).decode()
s.sendall(f"GET /stream HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
          f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n".encode())
buf = b""
while b"\r\n\r\n" not in buf:
    buf += s.recv(4096)
buf = buf.split(b"\r\n\r\n", 1)[1]
def read(n):
    global buf
    while len(buf) < n:
        chunk = s.recv(1 << 20)
        if not chunk: raise EOFError
        buf += chunk
    out, buf = buf[:n], buf[n:]
    return out
frames = nbytes = 0
end = time.time() + secs
try:
    while time.time() < end:
        b0, b1 = read(2)
        n = b1 & 0x7f
        if n == 126: n = struct.unpack(">H", read(2))[0]
        elif n == 127: n = struct.unpack(">Q", read(8))[0]
        read(n)
        if b0 & 0x0f == 2: frames += 1; nbytes += n
except EOFError:
    pass
print(f"frames {frames} bytes {nbytes}")
