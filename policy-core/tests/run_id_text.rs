//! The text form of a blob's run id: what the swarm manifest records and the MCU prints at
//! boot, so the two can be compared by eye or by a flashing tool.

use policy_core::blob::RunIdText;

#[test]
fn printable_ids_print_as_themselves_up_to_the_padding() {
    assert_eq!(
        RunIdText(b"9f3e0a11c2d4b5e6").to_string(),
        "9f3e0a11c2d4b5e6"
    );
    assert_eq!(
        RunIdText(b"testkit-random\0\0").to_string(),
        "testkit-random"
    );
}

#[test]
fn other_ids_print_as_all_their_bytes_in_hex() {
    // A space, a byte after the padding, an empty id, and an id that itself reads "0x…".
    let cases: [(&[u8; 16], &str); 4] = [
        (
            b"run 1\0\0\0\0\0\0\0\0\0\0\0",
            "0x72756e20310000000000000000000000",
        ),
        (
            b"run1\0\0\0\0\0\0\0\0\0\0\0\x01",
            "0x72756e31000000000000000000000001",
        ),
        (&[0; 16], "0x00000000000000000000000000000000"),
        (b"0x00000000000000", "0x30783030303030303030303030303030"),
    ];
    for (id, text) in cases {
        assert_eq!(RunIdText(id).to_string(), text);
    }
}
