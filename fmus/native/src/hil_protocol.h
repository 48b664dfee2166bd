/* ThrustTube HIL protocol, versions 1 and 2 (docs/hil.md): the C twin of fmus/hil/protocol.py.
 * Fixed little-endian datagrams: a 16-byte header (magic "TTHL", version, type, length, session,
 * sequence number), a body and, in version 1, a CRC-32 (IEEE 802.3) of all bytes before it; in
 * version 2 instead an HMAC-SHA-256 tag of them, truncated to 16 bytes, under a pre-shared key. */
#ifndef HIL_PROTOCOL_H
#define HIL_PROTOCOL_H

#include <stddef.h>
#include <stdint.h>

#include "hil_constants.h" /* versions, sizes, flags, status bits, reasons: from protocol.py */

typedef struct {
    uint32_t session, seq;
    double t, u1, u2;
    uint32_t flags;
} HilCommand;

typedef struct {
    uint32_t session, seq;
    double device_time, x1, v1, x2, v2, f1, f2;
    uint32_t status, rejected;
} HilState;

typedef struct {
    unsigned long accepted, retries, gaps;
    unsigned long rejected[HIL_REASONS];
} HilCounters;

/* The reason's name as in fmus/hil/protocol.py REASONS ("truncated", ...). */
const char *hil_reason_name(int reason);

uint32_t hil_crc32(const unsigned char *data, size_t n);

/* Write the 48 bytes of a command datagram to out. */
void hil_pack_command(const HilCommand *c, unsigned char out[HIL_COMMAND_SIZE]);
/* Write the 84 bytes of a state datagram to out. */
void hil_pack_state(const HilState *s, unsigned char out[HIL_STATE_SIZE]);

/* Validate a datagram in the order of docs/hil.md; HIL_OK and *cmd or *state filled (whichever
 * expected_type says; the other may be NULL), else the rejection reason. */
int hil_parse(const unsigned char *data, size_t n, int expected_type, HilCommand *cmd, HilState *state);

/* The same under a key: key == NULL is version 1 (the functions above), else version 2 with the
 * HMAC-SHA-256 tag under key[0..key_len). Packing returns the datagram's size. */
size_t hil_pack_command_key(const HilCommand *c, const unsigned char *key, size_t key_len,
                            unsigned char out[HIL_MAX_DATAGRAM]);
size_t hil_pack_state_key(const HilState *s, const unsigned char *key, size_t key_len,
                          unsigned char out[HIL_MAX_DATAGRAM]);
int hil_parse_key(const unsigned char *data, size_t n, int expected_type, const unsigned char *key, size_t key_len,
                  HilCommand *cmd, HilState *state);

unsigned long hil_total_rejected(const HilCounters *c);

#endif
