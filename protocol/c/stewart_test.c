/*
 * Test program for the generated stewart.c and stewart_e2e.c (driven by tests/test_protocol_c.py).
 *
 *   stewart_test pack          read "<id> <Signal>=<value> ..." lines (SI values, every signal but CRC),
 *                              print "<id> <hex>": packed by stewart.c, CRC set by stewart_e2e.c
 *   stewart_test unpack        read "<id> <hex>" lines, print "<id> crc=ok|bad|none <Signal>=<value> ..."
 *   stewart_test crc           print the CRC-8 SAE J1850 of "123456789" (expect 4b)
 *   stewart_test alive A...    print the E2E receiver status (0..4) for each alive counter
 *
 * Every frame of stewart.dbc is handled: one signal list per frame kind below, in DBC order,
 * expands into the pack and unpack functions of each of its messages. A kind whose list
 * starts with CRC is E2E protected.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "stewart.h"
#include "stewart_e2e.h"

#define MAX_SIGNALS 8

/* Signal lists: X(message, struct member, DBC name). */
#define ESTOP_SIGNALS(X, M) X(M, crc, "CRC") X(M, alive, "Alive") X(M, reason, "Reason")
#define SYNC_SIGNALS(X, M) X(M, crc, "CRC") X(M, alive, "Alive") X(M, time, "Time")
#define EMCY_SIGNALS(X, M) X(M, crc, "CRC") X(M, alive, "Alive") X(M, state, "State") X(M, fault, "Fault") \
    X(M, faults, "Faults") X(M, position, "Position")
#define SETPOINT_SIGNALS(X, M) X(M, crc, "CRC") X(M, alive, "Alive") X(M, time, "Time") \
    X(M, position, "Position") X(M, velocity, "Velocity")
#define STATUS_SIGNALS(X, M) X(M, crc, "CRC") X(M, alive, "Alive") X(M, state, "State") \
    X(M, position, "Position") X(M, velocity, "Velocity") X(M, following_error, "FollowingError") \
    X(M, fault, "Fault")
#define COMMAND_SIGNALS(X, M) X(M, crc, "CRC") X(M, alive, "Alive") X(M, command, "Command") \
    X(M, sequence, "Sequence")
#define COMMAND_ACK_SIGNALS(X, M) X(M, crc, "CRC") X(M, alive, "Alive") X(M, result, "Result") \
    X(M, command, "Command") X(M, sequence, "Sequence") X(M, state, "State") X(M, causes, "Causes")
#define DIAGNOSTIC_SIGNALS(X, M) X(M, bad_crc, "BadCrc") X(M, bad_counter, "BadCounter") \
    X(M, implausible, "Implausible") X(M, malformed, "Malformed") X(M, foreign, "Foreign") \
    X(M, lead, "Lead") X(M, lead_min, "LeadMin") X(M, sync_gap, "SyncGap")
#define PARAM_REPLY_SIGNALS(X, M) X(M, crc, "CRC") X(M, alive, "Alive") X(M, write, "Write") \
    X(M, param, "Param") X(M, result, "Result") X(M, value, "Value")
#define PARAM_REQUEST_SIGNALS(X, M) X(M, crc, "CRC") X(M, alive, "Alive") X(M, write, "Write") \
    X(M, param, "Param") X(M, value, "Value")
#define HOST_HEARTBEAT_SIGNALS(X, M) X(M, crc, "CRC") X(M, alive, "Alive") X(M, version, "Version")
#define HEARTBEAT_SIGNALS(X, M) X(M, crc, "CRC") X(M, alive, "Alive") X(M, state, "State") \
    X(M, version, "Version") X(M, faults, "Faults") X(M, uptime, "Uptime")

/* Every message: X(message, MESSAGE, KIND); per-node kinds once per node id 1..6. */
#define NODES(X, m, M, K) X(m##_1, M##_1, K) X(m##_2, M##_2, K) X(m##_3, M##_3, K) \
    X(m##_4, M##_4, K) X(m##_5, M##_5, K) X(m##_6, M##_6, K)
#define MESSAGES(X) \
    X(estop, ESTOP, ESTOP) X(sync, SYNC, SYNC) X(host_heartbeat, HOST_HEARTBEAT, HOST_HEARTBEAT) \
    NODES(X, emcy, EMCY, EMCY) NODES(X, setpoint, SETPOINT, SETPOINT) NODES(X, status, STATUS, STATUS) \
    NODES(X, command, COMMAND, COMMAND) NODES(X, command_ack, COMMAND_ACK, COMMAND_ACK) \
    NODES(X, diagnostic, DIAGNOSTIC, DIAGNOSTIC) NODES(X, param_reply, PARAM_REPLY, PARAM_REPLY) \
    NODES(X, param_request, PARAM_REQUEST, PARAM_REQUEST) NODES(X, heartbeat, HEARTBEAT, HEARTBEAT)
#define KINDS(X) X(ESTOP) X(SYNC) X(EMCY) X(SETPOINT) X(STATUS) X(COMMAND) X(COMMAND_ACK) X(DIAGNOSTIC) \
    X(PARAM_REPLY) X(PARAM_REQUEST) X(HOST_HEARTBEAT) X(HEARTBEAT)

#define ENCODE_SIGNAL(m, member, name) msg.member = stewart_##m##_##member##_encode(values_p[i++]);
#define DECODE_SIGNAL(m, member, name) values_p[i++] = stewart_##m##_##member##_decode(msg.member);
#define SIGNAL_NAME(m, member, name) name,

/* pack_<message>(values, dst, size) and unpack_<message>(src, size, values): generated stewart.c calls. */
#define DEFINE_MESSAGE(m, M, K) \
    static int pack_##m(const double *values_p, uint8_t *dst_p, size_t size) \
    { \
        struct stewart_##m##_t msg; \
        size_t i = 0u; \
        (void)stewart_##m##_init(&msg); \
        K##_SIGNALS(ENCODE_SIGNAL, m) \
        return stewart_##m##_pack(dst_p, &msg, size); \
    } \
    static int unpack_##m(const uint8_t *src_p, size_t size, double *values_p) \
    { \
        struct stewart_##m##_t msg; \
        size_t i = 0u; \
        if (stewart_##m##_unpack(&msg, src_p, size) != 0) { \
            return -1; \
        } \
        K##_SIGNALS(DECODE_SIGNAL, m) \
        return 0; \
    }
MESSAGES(DEFINE_MESSAGE)

#define DEFINE_NAMES(K) static const char *const K##_names[] = { K##_SIGNALS(SIGNAL_NAME, K) NULL };
KINDS(DEFINE_NAMES)

/** One message of stewart.dbc: id, length, signal names (NULL-terminated) and its codec. */
struct message {
    unsigned id;
    size_t length;
    const char *const *names_p;
    int (*pack)(const double *values_p, uint8_t *dst_p, size_t size);
    int (*unpack)(const uint8_t *src_p, size_t size, double *values_p);
};

#define MESSAGE_ENTRY(m, M, K) { STEWART_##M##_FRAME_ID, STEWART_##M##_LENGTH, K##_names, pack_##m, unpack_##m },
static const struct message messages[] = { MESSAGES(MESSAGE_ENTRY) };

static const struct message *find_message(unsigned id)
{
    size_t i;

    for (i = 0u; i < sizeof(messages) / sizeof(messages[0]); i++) {
        if (messages[i].id == id) {
            return &messages[i];
        }
    }
    return NULL;
}

static int is_protected(const struct message *message_p)
{
    return strcmp(message_p->names_p[0], "CRC") == 0;
}

static int signal_index(const struct message *message_p, const char *name_p, size_t length)
{
    int i;

    for (i = 0; message_p->names_p[i] != NULL; i++) {
        if (strlen(message_p->names_p[i]) == length && strncmp(message_p->names_p[i], name_p, length) == 0) {
            return i;
        }
    }
    return -1;
}

/* Parse "<Signal>=<value> ..." into values_p; every signal but CRC exactly once. */
static int parse_values(const struct message *message_p, char *text_p, double *values_p)
{
    int given[MAX_SIGNALS] = { 0 };
    int count = is_protected(message_p);
    char *field_p;

    for (field_p = strtok(text_p, " \t\r\n"); field_p != NULL; field_p = strtok(NULL, " \t\r\n")) {
        char *equals_p = strchr(field_p, '=');
        char *end_p;
        int i = (equals_p == NULL) ? -1 : signal_index(message_p, field_p, (size_t)(equals_p - field_p));

        if (i < 0 || given[i] || strcmp(message_p->names_p[i], "CRC") == 0) {
            return -1;
        }
        values_p[i] = strtod(equals_p + 1, &end_p);
        if (end_p == equals_p + 1 || *end_p != '\0') {
            return -1;
        }
        given[i] = 1;
        count++;
    }
    return (message_p->names_p[count] == NULL) ? 0 : -1;
}

static void print_hex(const uint8_t *data_p, size_t length)
{
    size_t i;

    for (i = 0u; i < length; i++) {
        printf("%02x", data_p[i]);
    }
}

/* Pack with CRC 0, compute the E2E CRC over the packed bytes, pack again with it (SPEC.md). */
static int pack_line(char *line_p)
{
    double values[MAX_SIGNALS];
    uint8_t data[8];
    const struct message *message_p;
    unsigned id;
    int used;

    if (sscanf(line_p, "%x%n", &id, &used) != 1 || (message_p = find_message(id)) == NULL
            || parse_values(message_p, line_p + used, values) != 0) {
        return -1;
    }
    if (is_protected(message_p)) {
        values[0] = 0.0;
        if (message_p->pack(values, data, sizeof(data)) < 0) {
            return -1;
        }
        values[0] = (double)stewart_e2e_crc((uint16_t)id, data, message_p->length);
    }
    if (message_p->pack(values, data, sizeof(data)) != (int)message_p->length) {
        return -1;
    }
    printf("0x%03x ", id);
    print_hex(data, message_p->length);
    printf("\n");
    return 0;
}

static int parse_frame(const char *line_p, unsigned *id_p, uint8_t *data_p, size_t *length_p)
{
    char hex[64];
    size_t i;

    if (sscanf(line_p, "%x %63s", id_p, hex) != 2 || strlen(hex) % 2u != 0u || strlen(hex) > 16u) {
        return -1;
    }
    *length_p = strlen(hex) / 2u;
    for (i = 0u; i < *length_p; i++) {
        unsigned byte;
        if (sscanf(&hex[2u * i], "%2x", &byte) != 1) {
            return -1;
        }
        data_p[i] = (uint8_t)byte;
    }
    return 0;
}

static int unpack_line(char *line_p)
{
    double values[MAX_SIGNALS];
    uint8_t data[8];
    const struct message *message_p;
    unsigned id;
    size_t length;
    int i;

    if (parse_frame(line_p, &id, data, &length) != 0 || (message_p = find_message(id)) == NULL
            || length != message_p->length || message_p->unpack(data, length, values) != 0) {
        return -1;
    }
    printf("0x%03x crc=%s", id, !is_protected(message_p) ? "none"
           : (stewart_e2e_crc((uint16_t)id, data, length) == data[0]) ? "ok" : "bad");
    for (i = 0; message_p->names_p[i] != NULL; i++) {
        printf(" %s=%.17g", message_p->names_p[i], values[i]);
    }
    printf("\n");
    return 0;
}

static int each_line(int (*handle)(char *line_p))
{
    char line[512];
    char copy[sizeof(line)];

    while (fgets(line, sizeof(line), stdin) != NULL) {
        memcpy(copy, line, sizeof(line));
        if (handle(line) != 0) {
            fprintf(stderr, "stewart_test: bad input line: %s", copy);
            return 2;
        }
    }
    return 0;
}

int main(int argc, char **argv)
{
    if (argc >= 2 && strcmp(argv[1], "pack") == 0) {
        return each_line(pack_line);
    }
    if (argc >= 2 && strcmp(argv[1], "unpack") == 0) {
        return each_line(unpack_line);
    }
    if (argc >= 2 && strcmp(argv[1], "crc") == 0) {
        printf("%02x\n", stewart_crc8_sae_j1850((const uint8_t *)"123456789", 9u));
        return 0;
    }
    if (argc >= 2 && strcmp(argv[1], "alive") == 0) {
        struct stewart_e2e_rx rx;
        int i;

        stewart_e2e_rx_init(&rx, STEWART_E2E_MAX_DELTA);
        for (i = 2; i < argc; i++) {
            printf("%d\n", (int)stewart_e2e_rx_check(&rx, (uint8_t)atoi(argv[i])));
        }
        return 0;
    }
    fprintf(stderr, "usage: stewart_test pack|unpack|crc|alive A...\n");
    return 2;
}
