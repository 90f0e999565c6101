"""PFV writer: a frame's PFV stream into one of two frame buffers in external memory.

Frame f (counted from its `first` item) goes to buffer f % 2, pixel (r, c) at
word f % 2 * frame_words + r * max_width + c (byte address: times
mem_word_bytes). Items are gathered into write bursts of up to mem_burst
words within a line; a burst is written once all its words are held. For each
buffer the writer reports the rows written so far (a row counts once its last
burst has been transferred), the width (from row 0) and whether the frame is
complete. A malformed frame (its `error` item) is complete with the rows
whose next row had begun before the error (the row of its last item does not
count, complete or not); one that failed before its first item is a frame of
no rows. Items outside a frame are dropped.

Frame f + 2 reuses frame f's buffer: its `first` item waits (the PFV stream is
held) until `released` (frames whose readers are done, counted) reaches f + 1.
Throughput: one item per cycle while the memory keeps up, plus one cycle
after a frame's last item. Legal: everything CoreParams allows.
"""

from amaranth.hdl import Module, Signal, unsigned
from amaranth.lib import data, fifo, stream, wiring
from amaranth.lib.wiring import In, Out

from .avalon import avalon_master_signature
from .layouts import pfv_layout, pixel_tag_layout

__all__ = ["PfvWriter", "frame_state_signature"]


def frame_state_signature(params):
    """What the writer says of one frame buffer."""
    return wiring.Signature({
        "rows": Out(range(params.max_height + 1)),   # rows written to memory
        "width": Out(range(params.max_width + 1)),   # known once row 0 is written
        "complete": Out(1),                          # no more rows will come
    })


def _burst_layout(params):
    return data.StructLayout({
        "row": unsigned(params.row_bits), "col": unsigned(params.col_bits),
        "count": range(params.mem_burst + 1),        # 0: markers only, no transfer
        "buffer": unsigned(1),
        "start": unsigned(1),                        # the frame's first burst
        "row_end": unsigned(1), "frame_end": unsigned(1),
    })


class PfvWriter(wiring.Component):
    """PFV items in, write bursts out.

    Members
    -------
    pfv : In(stream.Signature(pfv_layout(params, pixel_tag_layout(params))))
    bus : Out(avalon_master_signature(params, read=False))
    buffers : Out(frame_state_signature(params)).array(2)
    started : Out(16)
        Frames whose first burst has been taken (wraps); frame f's buffer state
        is valid once started - f (mod 2^16) is 1 or 2.
    released : In(16)
        Frames whose buffer may be overwritten (wraps).
    """

    def __init__(self, params):
        self.params = params
        super().__init__({
            "pfv": In(stream.Signature(pfv_layout(params, pixel_tag_layout(params)))),
            "bus": Out(avalon_master_signature(params, read=False)),
            "buffers": Out(frame_state_signature(params)).array(2),
            "started": Out(16),
            "released": In(16),
        })

    def elaborate(self, platform):
        m = Module()
        p = self.params
        m.submodules.words = words = fifo.SyncFIFOBuffered(
            width=p.num_fields, depth=2 * p.mem_burst)
        m.submodules.bursts = bursts = fifo.SyncFIFOBuffered(
            width=_burst_layout(p).size, depth=4)
        self._gather(m, words, bursts)
        self._write(m, words, bursts)
        return m

    def _gather(self, m, words, bursts):
        """Items into the word FIFO and burst descriptors into the burst FIFO."""
        p, item = self.params, self.pfv.payload
        tag = item.tag
        begun = Signal(16)                  # frames begun
        in_frame, closing = Signal(), Signal()
        open_ = Signal(_burst_layout(p))    # the burst being gathered
        desc = data.View(_burst_layout(p), bursts.w_data)

        may_begin = (begun - self.released)[:16] < 2
        room = words.w_rdy & bursts.w_rdy
        opens = tag.first | (tag.error & ~in_frame)           # the item begins a frame
        m.d.comb += self.pfv.ready.eq(room & ~closing & (~opens | may_begin))
        take = self.pfv.valid & self.pfv.ready
        m.d.comb += [words.w_data.eq(item.pfv), desc.eq(open_)]

        # the cases of a cycle, as plain expressions (enables must be defined
        # from cycle 0 in every simulator)
        new_row = tag.row != open_.row
        begin = ~closing & take & tag.first & ~tag.error
        empty = ~closing & take & ~in_frame & tag.error        # failed before its first item
        abort = ~closing & ~begin & take & in_frame & tag.error
        extend = ~closing & ~begin & ~abort & take & in_frame
        split = extend & (new_row | (open_.count == p.mem_burst))
        m.d.comb += [
            words.w_en.eq(begin | extend),
            bursts.w_en.eq(closing | (abort & (open_.count != 0)) | split),
        ]
        with m.If(closing):                 # after a last or error item: close the frame
            m.d.comb += [desc.row_end.eq(open_.count != 0), desc.frame_end.eq(1)]
            with m.If(bursts.w_rdy):
                m.d.sync += [closing.eq(0), in_frame.eq(0)]
        with m.If(begin):
            m.d.sync += [begun.eq(begun + 1), in_frame.eq(1), closing.eq(tag.last),
                         open_.row.eq(0), open_.col.eq(0), open_.count.eq(1),
                         open_.buffer.eq(begun[0]), open_.start.eq(1)]
        with m.If(empty):                   # a frame of no rows
            m.d.sync += [begun.eq(begun + 1), closing.eq(1), open_.row.eq(0), open_.col.eq(0),
                         open_.count.eq(0), open_.buffer.eq(begun[0]), open_.start.eq(1)]
        with m.If(abort):                   # the row under way does not count
            m.d.comb += desc.row_end.eq(0)
            m.d.sync += [closing.eq(1), open_.count.eq(0), open_.start.eq(0)]
        with m.If(extend):
            m.d.comb += desc.row_end.eq(new_row)
            with m.If(split):
                m.d.sync += [open_.row.eq(tag.row), open_.col.eq(tag.col),
                             open_.count.eq(1), open_.start.eq(0)]
            with m.Else():
                m.d.sync += open_.count.eq(open_.count + 1)
            m.d.sync += closing.eq(tag.last)

    def _write(self, m, words, bursts):
        """Burst descriptors into Avalon write bursts, and the buffers' state."""
        p, bus = self.params, self.bus
        desc = data.View(_burst_layout(p), bursts.r_data)
        cur = Signal(_burst_layout(p))
        left = Signal(range(p.mem_burst + 1))          # beats of the burst still to go
        word = cur.buffer * p.frame_words + cur.row * p.max_width + cur.col
        m.d.comb += [bus.address.eq(word * p.mem_word_bytes), bus.burstcount.eq(cur.count),
                     bus.writedata.eq(words.r_data), bus.write.eq((left != 0) & words.r_rdy)]

        def finish(burst):
            for b, state in enumerate(self.buffers):
                with m.If(burst.buffer == b):
                    with m.If(burst.row_end):
                        m.d.sync += state.rows.eq(state.rows + 1)
                        with m.If(burst.row == 0):
                            m.d.sync += state.width.eq(burst.col + burst.count)
                    with m.If(burst.frame_end):
                        m.d.sync += state.complete.eq(1)

        beat = bus.write & ~bus.waitrequest
        m.d.comb += [bursts.r_en.eq(left == 0), words.r_en.eq(beat)]
        with m.If(left == 0):
            with m.If(bursts.r_rdy):
                with m.If(desc.start):
                    m.d.sync += self.started.eq(self.started + 1)
                    for b, state in enumerate(self.buffers):
                        with m.If(desc.buffer == b):
                            m.d.sync += [state.rows.eq(0), state.width.eq(0),
                                         state.complete.eq(0)]
                with m.If(desc.count == 0):
                    finish(desc)
                with m.Else():
                    m.d.sync += [cur.eq(desc), left.eq(desc.count)]
        with m.Elif(beat):
            m.d.sync += left.eq(left - 1)
            with m.If(left == 1):
                finish(cur)
        return m
