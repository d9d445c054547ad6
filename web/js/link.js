// The link of the picked robot: the header's badge and reason, the lost-link banner, the link
// panel's statistics, and the state of the page's telemetry socket.

const $ = (id) => document.getElementById(id);

export class LinkPanel {
  constructor() {
    this.renders = 0; // status renders, for the browser tests
  }

  /** Shows `status` (once per status message). */
  render(s) {
    if (!s) return;
    this.renders++;
    $('link-badge').textContent = s.link;
    $('link-badge').dataset.state = s.link;
    $('link-reason').textContent = s.reason || '';
    const lost = s.link === 'lost' || s.link === 'error';
    $('lost-banner').hidden = !lost;
    $('lost-text').textContent = lost ? `${s.name}: link ${s.link}: ${s.reason || 'no reason given'} — showing the last known pose and state. Stop is still sent; the page says if it was not delivered.` : '';
    $('banner-stop').textContent = `Stop ${s.name}`;
    const st = s.stats;
    const rows = [
      ['state', s.link + (s.reason ? ` — ${s.reason}` : '')],
      ['round trip', st.rtt_ms == null ? '—' : `${st.rtt_ms.toFixed(0)} ms`],
      ['loss', `${st.loss_percent.toFixed(2)} % (${st.lost_frames} frames)`],
      ['CRC errors', st.crc_errors],
      ['retransmissions', st.retransmissions],
      ['frames in / out', `${st.frames_in} / ${st.frames_out}`],
      ['protocol', s.robot ? `v${s.robot.protocol_version}` : '—'],
      ['boot id', s.robot ? s.robot.boot_id : '—'],
      ['capacity', s.robot ? `${s.robot.waypoint_capacity} waypoints` : '—'],
      ['failsafe', s.robot ? `${s.robot.failsafe.action === 'stop' ? 'stops' : 'carries on'} after ${(s.robot.failsafe.timeout_ms / 1000).toFixed(1)} s of silence` : '—'],
      ['address', s.address],
    ];
    $('link-panel').replaceChildren(...rows.flatMap(([k, v]) => {
      const dt = document.createElement('dt'); dt.textContent = k;
      const dd = document.createElement('dd'); dd.textContent = v; dd.dataset.field = k;
      return [dt, dd];
    }));
  }

  socket(text) {
    $('ws-state').textContent = `telemetry: ${text}`;
  }
}
