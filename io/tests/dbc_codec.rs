//! The DBC signal codec against cantools, an independent decoder: Intel and
//! Motorola byte order, signed and unsigned, factors and offsets; and skyloop's
//! own frames with their E2E bytes.

use std::path::Path;
use std::process::Command;

use skyloop_io::can::codec::Database;
use skyloop_io::can::e2e::{crc8, LinkCounters, Reception, Sequence};
use skyloop_io::can::protocol::{CommandWire, Layout, SensorAssembly, SensorWire};
use skyloop_io::can::socket::Received;

const TEST_DBC: &str = r#"VERSION ""

NS_ :

BS_:

BU_: A B

BO_ 291 MIXED: 8 A
 SG_ IntelU12 : 0|12@1+ (0.5,10) [10|2057.5] "" B
 SG_ IntelS9 : 12|9@1- (0.25,0) [-64|63.75] "" B
 SG_ MotoU16 : 31|16@0+ (1,0) [0|65535] "" B
 SG_ MotoS11 : 45|11@0- (0.1,-3) [-105.4|99.7] "" B
 SG_ MotoS11b : 61|2@0- (1,0) [-2|1] "" B
 SG_ MotoU3 : 58|3@0+ (1,0) [0|7] "" B
"#;

fn cantools_decode(dbc: &Path, id: u32, data: &[u8]) -> serde_json::Value {
    let o = Command::new("python3")
        .arg("-c")
        .arg("import cantools, json, sys; db = cantools.database.load_file(sys.argv[1]); print(json.dumps(db.decode_message(int(sys.argv[2]), bytes.fromhex(sys.argv[3]), decode_choices=False)))")
        .arg(dbc)
        .arg(id.to_string())
        .arg(data.iter().map(|b| format!("{b:02x}")).collect::<String>())
        .output()
        .expect("python3 runs");
    assert!(
        o.status.success(),
        "cantools (pip install cantools): {}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).unwrap()
}

#[test]
fn intel_and_motorola_signals_decode_in_cantools_as_written() {
    let dir = std::env::temp_dir().join(format!("skyloop-dbc-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("mixed.dbc");
    std::fs::write(&path, TEST_DBC).unwrap();
    let db = Database::parse(&path, TEST_DBC).unwrap();
    let m = db.message("MIXED").unwrap();
    // MotoS11's DBC maximum (99.7) is more than its 11 bits hold (99.3): the largest case stays within the bits.
    let cases: [[f64; 6]; 3] = [
        [10.0, -64.0, 0.0, -105.4, -2.0, 0.0],
        [2057.5, 63.75, 65535.0, 99.3, 1.0, 7.0],
        [777.5, -0.25, 4660.0, -3.0, -1.0, 5.0],
    ];
    for values in cases {
        let mut data = [0u8; 8];
        for (s, v) in m.signals.iter().zip(values) {
            s.encode(&mut data, v).unwrap();
        }
        let decoded = cantools_decode(&path, m.id as u32, &data);
        for (s, v) in m.signals.iter().zip(values) {
            let theirs = decoded[&s.name].as_f64().unwrap();
            assert!(
                (theirs - v).abs() < 1e-9,
                "{}: wrote {v}, cantools reads {theirs}",
                s.name
            );
            assert!(
                (s.decode(&data) - v).abs() < 1e-9,
                "{}: we read back {}",
                s.name,
                s.decode(&data)
            );
        }
    }
    // Out of range, and NaN, are refused.
    let mut data = [0u8; 8];
    assert!(m.signals[0].encode(&mut data, 9.0).is_err());
    assert!(m.signals[3].encode(&mut data, f64::NAN).is_err());
    assert!(
        m.signals[3].encode(&mut data, 99.7).is_err(),
        "within [min|max] but beyond the 11 bits"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn crc8_j1850_has_its_published_check_value_and_sequences_are_judged() {
    // CRC-8/SAE-J1850: check value 0x4B over "123456789" (the CRC catalogue). Our CRC
    // covers the id's two bytes (low first) and the payload without its CRC byte:
    // id "12" and payload "3456789" plus a CRC slot cover exactly "123456789".
    let with_id = crc8(u16::from_le_bytes([b'1', b'2']), b"3456789\x00", 7);
    assert_eq!(with_id, 0x4B);
    let mut seq = Sequence::default();
    assert_eq!(seq.check(3), Reception::First);
    assert_eq!(seq.check(4), Reception::Ok);
    assert_eq!(seq.check(4), Reception::Repeated);
    assert_eq!(seq.check(7), Reception::Lost(2));
    assert_eq!(seq.check(8), Reception::Ok);
    assert_eq!(seq.check(0), Reception::Lost(7));
}

#[test]
fn skyloop_frames_round_trip_and_decode_in_cantools() {
    let dbc_path = Path::new(env!("CARGO_MANIFEST_DIR")).join("dbc/skyloop.dbc");
    let db = Database::load(&dbc_path).unwrap();
    let values = [
        0.31, -0.27, 1.5, -2.0, 0.012, -0.034, 0.25, 0.021, -0.018, 0.003, 0.0, 3.2, 22.22, -0.05,
    ];
    for layout in [Layout::Classic, Layout::Fd] {
        let wire = SensorWire::new(&db, layout).unwrap();
        let mut counters = LinkCounters::default();
        let mut out = [([0u8; 64], 0u16, 0usize); 5];
        let n = wire.encode(&values, (1 << 14) - 1, 1234, &mut counters, &mut out);
        assert_eq!(n, if layout == Layout::Fd { 1 } else { 5 });
        let mut asm = SensorAssembly::default();
        let mut whole = None;
        for (data, id, len) in out.iter().take(n) {
            let decoded = cantools_decode(&dbc_path, *id as u32, &data[..*len]);
            assert!(decoded.as_object().unwrap().len() >= 6);
            let r = Received {
                id: *id,
                data: *data,
                len: *len,
                fd: *len > 8,
                kernel_rx_ns: None,
            };
            whole = wire.take(&r, &mut asm, &mut counters).or(whole);
        }
        let f = whole.expect("a whole frame");
        assert!(f.link_ok && f.valid == (1 << 14) - 1 && f.cycle == 1234);
        for (a, b) in f.values.iter().zip(values) {
            assert!((a - b).abs() <= 0.001 + 1e-12, "{a} vs {b}");
        }
        // A flipped bit fails the CRC.
        let (mut data, id, len) = out[0];
        data[1] ^= 0x10;
        let mut asm = SensorAssembly::default();
        wire.take(
            &Received {
                id,
                data,
                len,
                fd: len > 8,
                kernel_rx_ns: None,
            },
            &mut asm,
            &mut counters,
        );
        assert_eq!(counters.corrupt, 1);
        // Commands: currents out of the DBC's range are refused, not sent.
        let cmd = CommandWire::new(&db, layout).unwrap();
        let mut buf = [0u8; 64];
        assert!(cmd
            .encode(&[0.3, 1.2, 2.0, 0.0], 0, 1234, 5, &mut counters, &mut buf)
            .is_some());
        let refused_before = counters.refused;
        assert!(cmd
            .encode(&[0.3, 1.2, 99.0, 0.0], 0, 1234, 5, &mut counters, &mut buf)
            .is_none());
        assert_eq!(counters.refused, refused_before + 1);
    }
}
