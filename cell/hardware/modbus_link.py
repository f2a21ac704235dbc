"""Two Modbus TCP transports for one device: inline non-blocking (default) and a client thread."""

from __future__ import annotations

import logging
import socket
import threading
import time

from pymodbus.client import ModbusTcpClient
from pymodbus.exceptions import ModbusException
from pymodbus.framer import FramerSocket
from pymodbus.pdu import DecodePDU
from pymodbus.pdu.register_message import ReadWriteMultipleRegistersRequest

from cell.hardware.registers import DeviceMap
from models.errors import HardwareError


class InlineModbusLink:
    """Non-blocking FC23 exchange driven from the control loop.

    Both exchange one Read/Write Multiple Registers request (function code 23) per control
    cycle, built and parsed by pymodbus, and keep at most one request in flight:

    - ``InlineModbusLink``: pymodbus' ``ReadWriteMultipleRegistersRequest`` and socket
      framer over a non-blocking socket owned by the control thread; ``submit`` sends,
      ``poll`` drains whatever replies arrived. No thread, no GIL hand-over, no blocking: the
      reply travels while the loop sleeps. A request unanswered after ``timeout_s`` is
      abandoned (a late reply is recognised by its transaction id and dropped).
    - ``ThreadModbusLink``: pymodbus' stock ``ModbusTcpClient`` in an I/O thread, woken by
      ``submit``; for devices or loops where a blocking client is preferred.
    """

    def __init__(self, host: str, port: int, device_map: DeviceMap, timeout_s: float):
        """Describe the link.

        Args:
            host: Device address.
            port: Modbus TCP port.
            device_map: Register map.
            timeout_s: Reply timeout after which a request is abandoned [s].
        """
        self.host, self.port, self.map, self.timeout_s = host, port, device_map, timeout_s
        self.framer = FramerSocket(DecodePDU(False))
        self.sock: socket.socket | None = None
        self.connected = False
        self.tid = 0
        self.in_flight_since: float | None = None
        self._rx = b""
        self.stats = {"requests": 0, "replies": 0, "errors": 0, "abandoned": 0}
        m = device_map
        self._request = ReadWriteMultipleRegistersRequest(
            read_address=m.read_address,
            read_count=len(m.state),
            write_address=m.write_address,
            write_registers=[0] * len(m.command),
            dev_id=m.device_id,
        )

    def connect(self) -> None:
        """Open the TCP connection (blocking, 1 s), then switch to non-blocking."""
        try:
            sock = socket.create_connection((self.host, self.port), timeout=1.0)
        except OSError as exc:
            raise HardwareError(f"cannot connect to {self.host}:{self.port} (Modbus TCP): {exc}") from exc
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        sock.setblocking(False)
        self.sock, self.connected = sock, True

    def close(self) -> None:
        """Close the connection."""
        if self.sock is not None:
            self.sock.close()
            self.sock = None
        self.connected = False

    def submit(self, words: list[int], now_s: float) -> bool:
        """Send the command block unless a request is still in flight; return True if sent."""
        if self.sock is None or not self.connected:
            return False
        if self.in_flight_since is not None:
            if now_s - self.in_flight_since < self.timeout_s:
                return False
            self.stats["abandoned"] += 1
        self.tid = self.tid % 0xFFFF + 1
        req = self._request  # one request object, reused: the block's size never changes
        if len(words) != req.write_count:
            raise HardwareError(f"{self.map.name} command block is {req.write_count} registers; got {len(words)}")
        req.write_registers, req.transaction_id = words, self.tid
        frame = self.framer.buildFrame(req)
        try:
            sent = self.sock.send(frame)
        except BlockingIOError:
            return False
        except OSError:
            self.connected = False
            return False
        if sent != len(frame):  # a partial frame would desynchronise the stream
            self.connected = False
            return False
        self.stats["requests"] += 1
        self.in_flight_since = now_s
        return True

    def poll(self) -> list[int] | None:
        """Return the state block of the reply to the request in flight, if it arrived."""
        sock = self.sock
        if sock is None:
            return None
        # One recv normally holds the whole reply (one request in flight, a 20-odd byte
        # frame); read again only while the reply to the request in flight is incomplete.
        latest = None
        while True:
            try:
                data = sock.recv(4096)
            except BlockingIOError:
                break
            except OSError:
                self.connected = False
                break
            if not data:  # peer closed
                self.connected = False
                break
            self._rx += data
            got, latest = self._parse(latest)
            if got:
                break
        return latest

    def _parse(self, latest: list[int] | None) -> tuple[bool, list[int] | None]:
        """Take the complete frames from the receive buffer; True once the awaited reply came."""
        got = False
        while self._rx:
            used, pdu = self.framer.handleFrame(self._rx, 0, 0)
            self._rx = self._rx[used:]
            if pdu is None:
                break
            if pdu.transaction_id != self.tid:
                continue  # reply to an abandoned request
            self.in_flight_since, got = None, True
            if pdu.isError() or len(pdu.registers) != len(self.map.state):
                self.stats["errors"] += 1
                continue
            self.stats["replies"] += 1
            latest = list(pdu.registers)
        return got, latest


class ThreadModbusLink:
    """FC23 exchange with pymodbus' blocking ``ModbusTcpClient`` in an I/O thread."""

    def __init__(self, host: str, port: int, device_map: DeviceMap, timeout_s: float):
        """Describe the link.

        Args:
            host: Device address.
            port: Modbus TCP port.
            device_map: Register map.
            timeout_s: Reply timeout of one request [s].
        """
        self.host, self.port, self.map, self.timeout_s = host, port, device_map, timeout_s
        self.client: ModbusTcpClient | None = None
        self.connected = False
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._pending: list[int] | None = None
        self._latest: list[int] | None = None
        self._busy = False
        self._thread: threading.Thread | None = None
        self.stats = {"requests": 0, "replies": 0, "errors": 0, "abandoned": 0}

    def connect(self) -> None:
        """Connect and start the I/O thread."""
        logging.getLogger("pymodbus").setLevel(logging.CRITICAL)  # the watchdog reports it
        self.client = ModbusTcpClient(
            self.host, port=self.port, timeout=self.timeout_s, retries=0, reconnect_delay=0.05
        )
        if not self.client.connect():
            raise HardwareError(f"cannot connect to {self.host}:{self.port} (Modbus TCP)")
        self.connected = True
        self._thread = threading.Thread(target=self._run, name=f"modbus-{self.port}", daemon=True)
        self._thread.start()

    def close(self) -> None:
        """Stop the thread and close the client."""
        self._stop.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        if self.client is not None:
            self.client.close()
        self.connected = False

    def submit(self, words: list[int], now_s: float) -> bool:
        """Hand the command block to the thread unless it is still busy; True if handed."""
        with self._lock:
            if self._busy:
                return False
            self._pending, self._busy = words, True
        self._wake.set()
        return True

    def poll(self) -> list[int] | None:
        """Return the newest state block since the last poll, if any."""
        with self._lock:
            latest, self._latest = self._latest, None
        return latest

    def _run(self) -> None:
        m, client = self.map, self.client
        while not self._stop.is_set():
            self._wake.wait(0.1)
            self._wake.clear()
            with self._lock:
                words, self._pending = self._pending, None
            if words is None:
                continue
            regs = None
            try:
                if not client.connected and not client.connect():
                    raise ConnectionError("reconnect refused")
                self.stats["requests"] += 1
                rr = client.readwrite_registers(
                    read_address=m.read_address,
                    read_count=len(m.state),
                    write_address=m.write_address,
                    values=words,
                    device_id=m.device_id,
                )
                if rr.isError() or len(rr.registers) != len(m.state):
                    self.stats["errors"] += 1
                else:
                    regs = list(rr.registers)
                    self.stats["replies"] += 1
                self.connected = True
            except (ModbusException, OSError):
                self.stats["errors"] += 1
                self.connected = bool(client.connected)
                time.sleep(0.001)
            with self._lock:
                if regs is not None:
                    self._latest = regs
                self._busy = False
