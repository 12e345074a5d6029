//! The A2L (ASAM MCD-2 MC) of a run's XCP slave, written with the `a2lfile`
//! crate from the slave's own tables (`skyloop_io::xcp::map`), so that the
//! file and the slave cannot disagree: a MEASUREMENT per recorded field, a
//! CHARACTERISTIC per tunable (with its bounds, and READ_ONLY where the run's
//! law lacks it), their units and conversions, and IF_DATA XCP with the
//! protocol layer, the DAQ processor, the two events and the UDP transport.
//!
//! `skyloop a2l SCHEDULE --out FILE.a2l` writes it; the slave serves the same
//! text through GET_ID type 4.

use a2lfile::{
    AddrType, ByteOrder, ByteOrderEnum, Characteristic, CharacteristicType, CompuMethod,
    CompuTabRef, CompuVtab, ConversionType, DataType, EcuAddress, FncValues, IndexMode,
    Measurement, PhysUnit, ReadOnly, RecordLayout, ValuePairsStruct,
};
use skyloop_io::xcp::map::{self, Kind, Param};

use skyloop_schedule::Schedule;

/// The IF_DATA XCP grammar the file carries: the part of the standard's
/// XCP A2ML that skyloop's slave uses, with the standard's names and order.
const XCP_A2ML: &str = r#"
  /begin A2ML
    struct Protocol_Layer {
      uint; uint; uint; uint; uint; uint; uint; uint;
      uchar;
      uint;
      enum { "BYTE_ORDER_MSB_LAST" = 0, "BYTE_ORDER_MSB_FIRST" = 1 };
      enum { "ADDRESS_GRANULARITY_BYTE" = 1, "ADDRESS_GRANULARITY_WORD" = 2, "ADDRESS_GRANULARITY_DWORD" = 4 };
      taggedstruct {
        ("OPTIONAL_CMD" enum {
          "GET_COMM_MODE_INFO" = 0xFB, "GET_ID" = 0xFA, "SET_MTA" = 0xF6, "UPLOAD" = 0xF5, "SHORT_UPLOAD" = 0xF4,
          "DOWNLOAD" = 0xF0, "SHORT_DOWNLOAD" = 0xED, "CLEAR_DAQ_LIST" = 0xE3, "SET_DAQ_PTR" = 0xE2, "WRITE_DAQ" = 0xE1,
          "SET_DAQ_LIST_MODE" = 0xE0, "START_STOP_DAQ_LIST" = 0xDE, "START_STOP_SYNCH" = 0xDD, "GET_DAQ_CLOCK" = 0xDC,
          "GET_DAQ_PROCESSOR_INFO" = 0xDA, "GET_DAQ_RESOLUTION_INFO" = 0xD9, "GET_DAQ_EVENT_INFO" = 0xD7,
          "FREE_DAQ" = 0xD6, "ALLOC_DAQ" = 0xD5, "ALLOC_ODT" = 0xD4, "ALLOC_ODT_ENTRY" = 0xD3
        })*;
      };
    };
    struct Event {
      char[101];
      char[9];
      uint;
      enum { "DAQ" = 1, "STIM" = 2, "DAQ_STIM" = 3 };
      uchar; uchar; uchar; uchar;
    };
    struct Daq {
      enum { "STATIC" = 0, "DYNAMIC" = 1 };
      uint; uint; uchar;
      enum { "OPTIMISATION_TYPE_DEFAULT" = 0 };
      enum { "ADDRESS_EXTENSION_FREE" = 0, "ADDRESS_EXTENSION_ODT" = 1, "ADDRESS_EXTENSION_DAQ" = 3 };
      enum { "IDENTIFICATION_FIELD_TYPE_ABSOLUTE" = 0, "IDENTIFICATION_FIELD_TYPE_RELATIVE_BYTE" = 1,
             "IDENTIFICATION_FIELD_TYPE_RELATIVE_WORD" = 2, "IDENTIFICATION_FIELD_TYPE_RELATIVE_WORD_ALIGNED" = 3 };
      enum { "GRANULARITY_ODT_ENTRY_SIZE_DAQ_BYTE" = 1, "GRANULARITY_ODT_ENTRY_SIZE_DAQ_WORD" = 2,
             "GRANULARITY_ODT_ENTRY_SIZE_DAQ_DWORD" = 4, "GRANULARITY_ODT_ENTRY_SIZE_DAQ_DLONG" = 8 };
      uchar;
      enum { "NO_OVERLOAD_INDICATION" = 0, "OVERLOAD_INDICATION_PID" = 1, "OVERLOAD_INDICATION_EVENT" = 2 };
      taggedstruct {
        "PRESCALER_SUPPORTED";
        "RESUME_SUPPORTED";
        block "TIMESTAMP_SUPPORTED" struct {
          uint;
          enum { "NO_TIME_STAMP" = 0, "SIZE_BYTE" = 1, "SIZE_WORD" = 2, "SIZE_DWORD" = 4 };
          enum { "UNIT_1NS" = 0, "UNIT_10NS" = 1, "UNIT_100NS" = 2, "UNIT_1US" = 3, "UNIT_10US" = 4, "UNIT_100US" = 5,
                 "UNIT_1MS" = 6, "UNIT_10MS" = 7, "UNIT_100MS" = 8, "UNIT_1S" = 9 };
          taggedstruct { "TIMESTAMP_FIXED"; };
        };
        (block "EVENT" struct Event)*;
      };
    };
    struct Xcp_On_Udp_Ip {
      uint;
      uint;
      taggedunion { "HOST_NAME" char[256]; "ADDRESS" char[15]; };
    };
    block "IF_DATA" taggedunion if_data {
      "XCP" struct {
        taggedstruct {
          block "PROTOCOL_LAYER" struct Protocol_Layer;
          block "DAQ" struct Daq;
        };
        taggedstruct {
          block "XCP_ON_UDP_IP" struct Xcp_On_Udp_Ip;
        };
      };
    };
  /end A2ML
"#;

/// A name A2L takes as an identifier: letters, digits, `_` and `.`.
fn ident(s: &str) -> String {
    let mut out: String = s
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '_' || c == '.' {
                c
            } else {
                '_'
            }
        })
        .collect();
    if !out.starts_with(|c: char| c.is_ascii_alphabetic() || c == '_') {
        out.insert(0, '_');
    }
    out
}

/// A2L's quoted strings take no `"`; the rest is the text as it is.
fn text(s: &str) -> String {
    s.replace('"', "'").replace('\\', "/")
}

/// The skeleton: PROJECT, MODULE, the A2ML, MOD_COMMON and IF_DATA XCP, which
/// `a2lfile` parses against the A2ML it carries.
fn skeleton(module: &str, host: &str, port: u16, controller_period_ms: u8) -> String {
    let events = [
        ("plant_cycle", "plant", 0, 1u8),
        ("controller_period", "ctrl", 1, controller_period_ms),
    ]
    .iter()
    .map(|(name, short, n, cycle)| {
        format!("        /begin EVENT \"{name}\" \"{short}\" {n} DAQ 0xFF {cycle} 6 0 /end EVENT\n")
    })
    .collect::<String>();
    format!(
        r#"ASAP2_VERSION 1 71
/begin PROJECT {module} "skyloop run {module}"
  /begin MODULE {module} "the plant and the controller of skyloop run {module}"
{XCP_A2ML}
    /begin MOD_COMMON "little-endian, byte-addressed"
      BYTE_ORDER MSB_LAST
    /end MOD_COMMON
    /begin IF_DATA XCP
      /begin PROTOCOL_LAYER 0x0100 1000 2000 0 0 0 0 0 0xFF {max_dto} BYTE_ORDER_MSB_LAST ADDRESS_GRANULARITY_BYTE
        OPTIONAL_CMD GET_COMM_MODE_INFO OPTIONAL_CMD GET_ID OPTIONAL_CMD SET_MTA OPTIONAL_CMD UPLOAD OPTIONAL_CMD SHORT_UPLOAD
        OPTIONAL_CMD DOWNLOAD OPTIONAL_CMD SHORT_DOWNLOAD OPTIONAL_CMD CLEAR_DAQ_LIST OPTIONAL_CMD SET_DAQ_PTR OPTIONAL_CMD WRITE_DAQ
        OPTIONAL_CMD SET_DAQ_LIST_MODE OPTIONAL_CMD START_STOP_DAQ_LIST OPTIONAL_CMD START_STOP_SYNCH OPTIONAL_CMD GET_DAQ_CLOCK
        OPTIONAL_CMD GET_DAQ_PROCESSOR_INFO OPTIONAL_CMD GET_DAQ_RESOLUTION_INFO OPTIONAL_CMD GET_DAQ_EVENT_INFO
        OPTIONAL_CMD FREE_DAQ OPTIONAL_CMD ALLOC_DAQ OPTIONAL_CMD ALLOC_ODT OPTIONAL_CMD ALLOC_ODT_ENTRY
      /end PROTOCOL_LAYER
      /begin DAQ DYNAMIC {max_daq} 2 0 OPTIMISATION_TYPE_DEFAULT ADDRESS_EXTENSION_FREE IDENTIFICATION_FIELD_TYPE_ABSOLUTE
          GRANULARITY_ODT_ENTRY_SIZE_DAQ_BYTE 0xFF NO_OVERLOAD_INDICATION
        PRESCALER_SUPPORTED
        /begin TIMESTAMP_SUPPORTED 1 SIZE_DWORD UNIT_1US /end TIMESTAMP_SUPPORTED
{events}      /end DAQ
      /begin XCP_ON_UDP_IP 0x0100 {port} ADDRESS "{host}" /end XCP_ON_UDP_IP
    /end IF_DATA
  /end MODULE
/end PROJECT
"#,
        max_dto = skyloop_io::xcp::server::MAX_DTO,
        max_daq = skyloop_io::xcp::daq::MAX_LISTS,
    )
}

fn datatype(kind: Kind) -> (DataType, f64, f64) {
    match kind {
        Kind::F64 => (DataType::Float64Ieee, -1e15, 1e15),
        Kind::U64 => (DataType::AUint64, 0.0, u64::MAX as f64),
        Kind::U32 => (DataType::Ulong, 0.0, u32::MAX as f64),
        Kind::U8 => (DataType::Ubyte, 0.0, 255.0),
    }
}

/// The conversion of values of `unit`: identical, showing the unit.
fn unit_method(unit: &str) -> String {
    if unit.is_empty() {
        "CM_number".into()
    } else {
        format!(
            "CM_{}",
            ident(
                &unit
                    .replace('/', "_per_")
                    .replace(' ', "_")
                    .replace(['(', ')'], "")
            )
        )
    }
}

/// The A2L of `params` and every recorded field, for a slave on `listen` whose
/// controller runs every `controller_period_ms`.
pub fn write(
    module: &str,
    listen: &str,
    params: &[Param],
    controller_period_ms: u64,
) -> Result<String, String> {
    let (host, port) = listen
        .rsplit_once(':')
        .ok_or_else(|| format!("`{listen}`: write HOST:PORT"))?;
    let port: u16 = port
        .parse()
        .map_err(|_| format!("`{port}` is not a port"))?;
    let module = ident(module);
    let (mut a2l, log) = a2lfile::load_from_string(
        &skeleton(
            &module,
            host,
            port,
            controller_period_ms.clamp(1, 255) as u8,
        ),
        None,
        true,
    )
    .map_err(|e| format!("the A2L skeleton does not parse: {e}"))?;
    if let Some(w) = log.first() {
        return Err(format!("the A2L skeleton: {w}"));
    }
    let m = &mut a2l.project.module[0];
    let signals = map::signals();
    let mut units: Vec<&str> = signals
        .iter()
        .map(|s| s.unit)
        .chain(params.iter().filter(|p| !p.switch).map(|p| p.unit.as_str()))
        .collect();
    units.sort();
    units.dedup();
    for u in units {
        m.compu_method.push(CompuMethod::new(
            unit_method(u),
            format!("identical, in {}", if u.is_empty() { "no unit" } else { u }),
            ConversionType::Identical,
            "%.6".into(),
            u.into(),
        ));
    }
    let mut switch = CompuMethod::new(
        "CM_switch".into(),
        "0 off, 1 on".into(),
        ConversionType::TabVerb,
        "%.0".into(),
        String::new(),
    );
    switch.compu_tab_ref = Some(CompuTabRef::new("VT_switch".into()));
    m.compu_method.push(switch);
    let mut vt = CompuVtab::new(
        "VT_switch".into(),
        "a switch".into(),
        ConversionType::TabVerb,
        2,
    );
    vt.value_pairs = vec![
        ValuePairsStruct::new(0.0, "off".into()),
        ValuePairsStruct::new(1.0, "on".into()),
    ];
    m.compu_vtab.push(vt);
    for (name, t) in [
        ("RL_float64", DataType::Float64Ieee),
        ("RL_ubyte", DataType::Ubyte),
    ] {
        let mut rl = RecordLayout::new(name.into());
        rl.fnc_values = Some(FncValues::new(1, t, IndexMode::ColumnDir, AddrType::Direct));
        m.record_layout.push(rl);
    }
    for s in &signals {
        let (t, lo, hi) = datatype(s.kind);
        let mut x = Measurement::new(
            ident(&s.name),
            text(&format!("{} ({} {})", s.doc, s.topic, s.field)),
            t,
            unit_method(s.unit),
            0,
            0.0,
            lo,
            hi,
        );
        x.ecu_address = Some(EcuAddress::new(s.address));
        if !s.unit.is_empty() {
            x.phys_unit = Some(PhysUnit::new(s.unit.into()));
        }
        x.byte_order = Some(ByteOrder::new(ByteOrderEnum::MsbLast));
        m.measurement.push(x);
    }
    for (i, p) in params.iter().enumerate() {
        let (layout, method) = if p.switch {
            ("RL_ubyte", "CM_switch".to_string())
        } else {
            ("RL_float64", unit_method(&p.unit))
        };
        let doc = if p.writable {
            p.doc.clone()
        } else {
            format!(
                "{} (read only: this run's law has no such parameter)",
                p.doc
            )
        };
        let mut c = Characteristic::new(
            ident(&p.name),
            text(&doc),
            CharacteristicType::Value,
            Param::address(i),
            layout.into(),
            0.0,
            method,
            p.min,
            p.max,
        );
        if !p.unit.is_empty() && !p.switch {
            c.phys_unit = Some(PhysUnit::new(p.unit.clone()));
        }
        if !p.writable {
            c.read_only = Some(ReadOnly::new());
        }
        m.characteristic.push(c);
    }
    let problems = a2l.check();
    if let Some(p) = problems.first() {
        return Err(format!("the A2L fails its own check: {p}"));
    }
    Ok(a2l.write_to_string())
}

/// The A2L of a schedule's run, its slave on `listen`.
pub fn of_schedule(schedule: &Schedule, listen: &str) -> Result<String, String> {
    let period_ms = (schedule.realtime.controller.period_ns / 1_000_000).max(1);
    write(&schedule.name, listen, &super::params(schedule), period_ms)
}
