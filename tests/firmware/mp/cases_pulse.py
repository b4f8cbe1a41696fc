# Cases for the two pulse readers: the PIO program (executed by the fake rp2) and the hard-IRQ edge
# timer, whose handler the fake machine calls between micropython.heap_lock() and heap_unlock().
import time

import machine
import micropython
import rxsim
from mputil import expect_equal

RX = 1
WIDTHS = (1000, 1001, 1234, 1500, 1999, 2000, 987, 2250)


def _measure_each(reader, tx):
    for w in WIDTHS:
        tx.queue.append(w)
        time.sleep_ms(20)
        expect_equal(reader.read(), w, f"measured width for a {w} us pulse")
        expect_equal(reader.read(), -1, "no new pulse until the next frame")


def case_pio_measures_exact_widths():
    import pulse_pio

    reader = pulse_pio.PioPulseReader(RX)
    tx = rxsim.PulseTrain(RX, None, first_at_us=5000)
    _measure_each(reader, tx)
    if reader._sm.executed < 1000:
        raise AssertionError("the PIO program barely ran: the fake is not executing it")


def case_pio_skips_a_pulse_already_high_at_start():
    machine.drive(RX, 1)  # the line is mid-pulse when the state machine starts
    import pulse_pio

    reader = pulse_pio.PioPulseReader(RX)
    time.sleep_us(700)
    machine.drive(RX, 0)
    time.sleep_ms(5)
    expect_equal(reader.read(), -1, "a partial pulse is not reported")
    rxsim.PulseTrain(RX, 1600, first_at_us=time.now() + 1000)
    time.sleep_ms(20)
    expect_equal(reader.read(), 1600, "the next full pulse")


def case_pio_line_stuck_high_or_low_reports_nothing():
    import pulse_pio

    reader = pulse_pio.PioPulseReader(RX)
    time.sleep_ms(100)
    expect_equal(reader.read(), -1, "stuck low")
    machine.drive(RX, 1)
    time.sleep_ms(100)
    expect_equal(reader.read(), -1, "stuck high")


def case_pio_read_drains_fifo_keeps_newest():
    import pulse_pio

    reader = pulse_pio.PioPulseReader(RX)
    tx = rxsim.PulseTrain(RX, None, period_us=3000, first_at_us=1000)
    tx.queue.extend([1100, 1200, 1300, 1400, 1500, 1600, 1700, 1800, 1900, 2000, 1050])
    time.sleep_ms(40)  # 11 pulses in, an 8-word FIFO: the newest ones are dropped, the oldest kept
    got = reader.read()
    expect_equal(got, 1800, "the newest width the full FIFO kept")
    expect_equal(reader._sm.rx_fifo(), 0, "FIFO drained")
    time.sleep_ms(3)
    tx.queue.append(1234)
    time.sleep_ms(6)
    expect_equal(reader.read(), 1234, "fresh pulse after the drain")


def case_irq_measures_exact_widths():
    import pulse_irq

    reader = pulse_irq.IrqPulseReader(RX)
    tx = rxsim.PulseTrain(RX, None, first_at_us=5000)
    _measure_each(reader, tx)
    expect_equal(machine.irq_calls(RX), 2 * len(WIDTHS), "one hard IRQ per edge")


def case_irq_handler_runs_with_heap_locked():
    # The fake calls every hard handler inside heap_lock(); prove that this really traps allocation
    # (so the test can fail), then run 500 pulses through the real handler.
    def allocating(pin):
        return [pin.value()]

    machine.Pin(5, machine.Pin.IN).irq(handler=allocating, trigger=machine.Pin.IRQ_RISING, hard=True)
    try:
        machine.drive(5, 1)
    except MemoryError:
        pass
    else:
        raise AssertionError("an allocating hard handler did not raise under heap_lock")
    micropython.heap_lock()
    expect_equal(micropython.heap_unlock(), 0, "lock depth: the fake unlocked after the failed handler")

    import pulse_irq

    reader = pulse_irq.IrqPulseReader(RX)
    tx = rxsim.PulseTrain(RX, 1500, first_at_us=5000)
    for _ in range(500):
        time.sleep_ms(20)
        expect_equal(reader.read(), 1500, "width")
    expect_equal(machine.irq_calls(RX), 1000, "every edge handled")
    expect_equal(tx.sent, 500, "pulses sent")


def case_irq_ignores_fall_without_rise():
    machine.drive(RX, 1)  # high before the handler is installed: the first fall has no rise
    import pulse_irq

    reader = pulse_irq.IrqPulseReader(RX)
    time.sleep_us(300)
    machine.drive(RX, 0)
    expect_equal(reader.read(), -1, "a fall without a rise is not a pulse")


def case_irq_width_across_ticks_wrap():
    time.set_now((1 << 30) - 700)  # the pulse straddles the ticks_us wrap
    import pulse_irq

    reader = pulse_irq.IrqPulseReader(RX)
    rxsim.PulseTrain(RX, 1500, first_at_us=time.now() + 100)
    time.sleep_ms(10)
    expect_equal(reader.read(), 1500, "width measured across the wrap")
